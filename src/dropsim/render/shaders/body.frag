#version 330
// Paper 3.7: the background behind the body (captured in a first pass) is looked up with an
// offset from the droplet normals (refraction), plus Fresnel reflection of an environment and
// specular highlights; wetness darkens the base colour. u_wet = 0 draws the dry body, 2 the
// wet surface without its water (what the water refracts), 1 the surface with its water.
in vec3 v_world;
in vec3 v_normal;
in vec4 v_tangent;
in vec2 v_uv;
out vec4 color;
uniform vec3 u_base;
uniform vec3 u_eye;
uniform vec3 u_light;
uniform vec2 u_size;
uniform int u_wet;
uniform int u_mode;          // 0 shaded, 1 coverage mask (for tests)
uniform float u_refraction;
uniform sampler2D u_normal_map;   // 0.5 + n / 2, tangent space (OpenGL +Y)
uniform sampler2D u_coverage;
uniform sampler2D u_wetness;
uniform sampler2D u_background;

vec3 sky(vec3 d) {
    return mix(vec3(0.55, 0.55, 0.52), mix(vec3(0.85, 0.9, 1.0), vec3(0.3, 0.45, 0.8), clamp(d.y, 0.0, 1.0)),
               smoothstep(-0.1, 0.1, d.y));
}

void main() {
    vec3 N = normalize(v_normal);
    vec3 T = normalize(v_tangent.xyz - N * dot(N, v_tangent.xyz));
    vec3 B = cross(N, T) * v_tangent.w;
    float cov = texture(u_coverage, v_uv).r;
    if (u_mode == 1) { color = vec4(vec3(u_wet == 1 ? cov : 0.0), 1.0); return; }
    vec3 L = normalize(u_light);
    vec3 V = normalize(u_eye - v_world);
    float wet = u_wet >= 1 ? texture(u_wetness, v_uv).r : 0.0;
    vec3 base = u_base * (1.0 - 0.45 * wet);
    vec3 dry = base * (0.25 + 0.75 * max(dot(N, L), 0.0));
    if (u_wet != 1 || cov < 0.01) { color = vec4(dry, 1.0); return; }
    vec3 n_ts = texture(u_normal_map, v_uv).xyz * 2.0 - 1.0;
    vec3 Nw = normalize(T * n_ts.x + B * n_ts.y + N * n_ts.z);
    vec2 screen = gl_FragCoord.xy / u_size;
    vec3 bend = Nw - N;
    vec2 offset = vec2(dot(bend, normalize(cross(V, vec3(0, 1, 0)) + 1e-6)), dot(bend, vec3(0, 1, 0)));
    vec3 refr = texture(u_background, clamp(screen - offset * u_refraction, 0.0, 1.0)).rgb;
    float cos_v = max(dot(Nw, V), 0.0);
    float fresnel = 0.02 + 0.98 * pow(1.0 - cos_v, 5.0);
    vec3 refl = sky(reflect(-V, Nw));
    vec3 H = normalize(L + V);
    float spec = pow(max(dot(Nw, H), 0.0), 120.0) * 2.5;
    vec3 water = mix(refr * vec3(0.92, 0.96, 1.0), refl, fresnel) + vec3(spec);
    color = vec4(mix(dry, water, clamp(cov, 0.0, 1.0)), 1.0);
}
