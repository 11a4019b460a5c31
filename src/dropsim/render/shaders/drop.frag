// air droplets: refracting spheres with Fresnel reflection of the sky and the sun's highlight;
// a streak (motion blur) is fainter the longer it is, as the drop spends less of the shutter
// time on each pixel
in vec3 v_world;
in vec3 v_normal;
in float v_stretch;
layout(location = 0) out vec4 color;
layout(location = 1) out vec4 wpos;
uniform vec3 u_eye;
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
    vec3 c = mix(refr, tone(sky(reflect(-V, N))), fresnel) + vec3(spec);
    wpos = vec4(v_world, 1.0);
    color = vec4(c, clamp(1.6 / (1.0 + v_stretch), 0.15, 1.0));
}
