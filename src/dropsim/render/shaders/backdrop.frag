#version 330
// a checker under a sky gradient, so that refraction is visible
in vec2 v_uv;
out vec4 color;
uniform vec2 u_size;
void main() {
    vec2 px = v_uv * u_size;
    float checker = mod(floor(px.x / 24.0) + floor(px.y / 24.0), 2.0);
    vec3 sky = mix(vec3(0.80, 0.86, 0.95), vec3(0.35, 0.50, 0.75), v_uv.y);
    vec3 floor_c = mix(vec3(0.25), vec3(0.75), checker);
    float t = smoothstep(0.30, 0.36, v_uv.y);
    color = vec4(mix(floor_c, sky, t), 1.0);
}
