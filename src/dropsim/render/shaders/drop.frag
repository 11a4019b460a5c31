#version 330
// air droplets: refracting spheres with Fresnel reflection and a highlight
in vec3 v_world;
in vec3 v_normal;
out vec4 color;
uniform vec3 u_eye;
uniform vec3 u_light;
uniform vec2 u_size;
uniform float u_refraction;
uniform sampler2D u_background;
void main() {
    vec3 N = normalize(v_normal);
    vec3 V = normalize(u_eye - v_world);
    vec2 screen = gl_FragCoord.xy / u_size;
    vec3 side = normalize(cross(V, vec3(0, 1, 0)) + 1e-6);
    vec2 offset = vec2(dot(N, side), dot(N, vec3(0, 1, 0)));
    vec3 refr = texture(u_background, clamp(screen - offset * u_refraction, 0.0, 1.0)).rgb;
    float fresnel = 0.02 + 0.98 * pow(1.0 - max(dot(N, V), 0.0), 5.0);
    vec3 H = normalize(normalize(u_light) + V);
    float spec = pow(max(dot(N, H), 0.0), 80.0) * 2.0;
    color = vec4(mix(refr, vec3(0.9, 0.95, 1.0), fresnel) + vec3(spec), 1.0);
}
