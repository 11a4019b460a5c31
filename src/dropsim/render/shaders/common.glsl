// shared by the shaders (prepended to each): the sky (environment and reflection), the sun
// (the key light, which moves with the camera) and the tone curve
uniform vec3 u_light;        // direction towards the sun (world)
uniform float u_overcast;    // 0 a clear sky with the sun, 1 a grey rainy one (no sun disc)

vec3 sky(vec3 d) {
    d = normalize(d);
    vec3 horizon = vec3(0.78, 0.82, 0.86), zenith = vec3(0.28, 0.42, 0.70);
    vec3 ground = vec3(0.30, 0.29, 0.27);
    vec3 c = d.y >= 0.0 ? mix(horizon, zenith, pow(clamp(d.y, 0.0, 1.0), 0.6))
                        : mix(horizon, ground, clamp(-d.y * 4.0, 0.0, 1.0));
    vec3 grey = d.y >= 0.0 ? mix(vec3(0.70, 0.72, 0.74), vec3(0.46, 0.48, 0.52),
                                 pow(clamp(d.y, 0.0, 1.0), 0.5))
                           : mix(vec3(0.62, 0.63, 0.64), ground * 0.8, clamp(-d.y * 4.0, 0.0, 1.0));
    c = mix(c, grey, u_overcast);
    float s = max(dot(d, normalize(u_light)), 0.0);
    c += (1.0 - u_overcast) * vec3(1.0, 0.95, 0.85) * (pow(s, 900.0) * 12.0 + pow(s, 12.0) * 0.25);
    return c;
}

vec3 tone(vec3 c) {          // a gentle filmic shoulder, identity-like below 0.6
    vec3 x = max(c, vec3(0.0));
    return mix(x, 1.0 - exp(-x * 1.25) * 0.95 - 0.05 * exp(-x * 12.0),
               smoothstep(0.55, 1.4, x));
}
