// shared by the shaders (prepended to each): the sky (environment and reflection), the sun
// (the key light, which moves with the camera) and the tone curve
uniform vec3 u_light;        // direction towards the sun (world)

vec3 sky(vec3 d) {
    d = normalize(d);
    vec3 horizon = vec3(0.78, 0.82, 0.86), zenith = vec3(0.28, 0.42, 0.70);
    vec3 ground = vec3(0.30, 0.29, 0.27);
    vec3 c = d.y >= 0.0 ? mix(horizon, zenith, pow(clamp(d.y, 0.0, 1.0), 0.6))
                        : mix(horizon, ground, clamp(-d.y * 4.0, 0.0, 1.0));
    float s = max(dot(d, normalize(u_light)), 0.0);
    c += vec3(1.0, 0.95, 0.85) * (pow(s, 900.0) * 12.0 + pow(s, 12.0) * 0.25);
    return c;
}

vec3 tone(vec3 c) {          // a gentle filmic shoulder, identity-like below 0.6
    vec3 x = max(c, vec3(0.0));
    return mix(x, 1.0 - exp(-x * 1.25) * 0.95 - 0.05 * exp(-x * 12.0),
               smoothstep(0.55, 1.4, x));
}
