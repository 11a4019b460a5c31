// The bodies and the water on them. u_wet = 0: the dry body; 2: the wet surface without its
// water (what the water refracts, pass 1); 1: the surface with its water (pass 2). Water is a
// lens: the view ray refracts into the drop's surface (normal and height from the maps, index
// of refraction u_ior); on an opaque body it lands on the surface under the water, through a
// glass body (u_glass) it leaves by the flat back face and goes on to what is behind (found
// through the world positions of pass 1), so a thick drop shows the scene behind inverted;
// where it cannot leave (total internal reflection) the drop's rim is dark. Fresnel reflection
// of the sky, a sharp highlight of the sun; wetness is a darker, glossier film.
in vec3 v_world;
in vec3 v_normal;
in vec4 v_tangent;
in vec2 v_uv;
layout(location = 0) out vec4 color;
layout(location = 1) out vec4 wpos;
uniform vec3 u_base;
uniform vec3 u_eye;
uniform vec2 u_size;
uniform int u_wet;
uniform int u_mode;          // 0 shaded, 1 coverage mask (for tests)
uniform int u_glass;
uniform float u_ior;
uniform float u_scene_scale; // metres: how far "far" is (sky lookups)
uniform mat4 u_view_proj;
uniform sampler2D u_normal_map;   // 0.5 + n / 2, tangent space (OpenGL +Y)
uniform sampler2D u_coverage;
uniform sampler2D u_wetness;
uniform sampler2D u_height;       // metres
uniform sampler2D u_background;   // pass 1 colour
uniform sampler2D u_bgpos;        // pass 1 world position (w = 1 on geometry)

vec2 to_screen(vec3 p) {
    vec4 c = u_view_proj * vec4(p, 1.0);
    return c.xy / max(c.w, 1e-6) * 0.5 + 0.5;
}

vec3 behind(vec3 p, vec3 dir, float dist) {
    // what a ray from p along dir sees, dist metres on: pass 1's colour there, or the sky
    vec2 s = to_screen(p + dir * dist);
    if (any(lessThan(s, vec2(0.0))) || any(greaterThan(s, vec2(1.0))))
        return tone(sky(dir));
    return texture(u_background, s).rgb;
}

void main() {
    vec3 N = normalize(v_normal);
    vec3 T = normalize(v_tangent.xyz - N * dot(N, v_tangent.xyz));
    vec3 B = cross(N, T) * v_tangent.w;
    float cov = texture(u_coverage, v_uv).r;
    wpos = vec4(v_world, 1.0);
    if (u_mode == 1) { color = vec4(vec3(u_wet == 1 ? cov : 0.0), 1.0); return; }
    vec3 L = normalize(u_light);
    vec3 V = normalize(u_eye - v_world);
    if (dot(N, V) < 0.0 && u_glass == 1) N = -N;          // a pane seen from behind
    vec2 screen = gl_FragCoord.xy / u_size;
    float wet = u_wet >= 1 ? texture(u_wetness, v_uv).r : 0.0;
    vec3 surf;
    if (u_glass == 1) {
        // clear glass: what is behind, a little darker, and the sky's reflection
        float f0 = 0.04 + 0.96 * pow(1.0 - max(dot(N, V), 0.0), 5.0);
        surf = mix(texture(u_background, screen).rgb * 0.94, tone(sky(reflect(-V, N))), f0);
        surf = mix(surf, surf * 0.92 + 0.03, wet * 0.5);   // a faint film where water ran
    } else {
        vec3 base = u_base * (1.0 - 0.28 * wet);            // wet film: darker ...
        float diff = 0.22 + 0.78 * max(dot(N, L), 0.0);
        vec3 H0 = normalize(L + V);
        float gloss = pow(max(dot(N, H0), 0.0), mix(8.0, 90.0, wet)) * mix(0.04, 0.55, wet);
        surf = tone(base * diff + vec3(gloss));              // ... and glossier
    }
    if (u_wet != 1 || cov < 0.01) { color = vec4(surf, 1.0); return; }
    vec3 n_ts = texture(u_normal_map, v_uv).xyz * 2.0 - 1.0;
    vec3 Nw = normalize(T * n_ts.x + B * n_ts.y + N * n_ts.z);
    float h = max(texture(u_height, v_uv).r, 0.0);
    vec3 t1 = refract(-V, Nw, 1.0 / u_ior);                 // into the water
    vec3 refr;
    float tir = 0.0;
    if (u_glass == 1) {
        vec3 t2 = refract(t1, N, u_ior);                     // out of the flat back face
        if (dot(t2, t2) < 1e-6) {
            tir = 1.0;
            refr = vec3(0.02, 0.025, 0.03);
        } else {
            vec4 bp = texture(u_bgpos, screen);
            float dist = bp.w > 0.5 ? distance(bp.xyz, v_world) : u_scene_scale * 20.0;
            refr = behind(v_world, t2, dist / max(dot(t2, -V) * 0.5 + 0.5, 0.3));
        }
    } else {
        // through the water down to the surface under it
        float down = max(dot(-t1, N), 0.2);
        refr = behind(v_world, t1, h / down);
    }
    float cos_v = max(dot(Nw, V), 0.0);
    float fresnel = 0.02 + 0.98 * pow(1.0 - cos_v, 5.0);
    vec3 refl = tone(sky(reflect(-V, Nw)));
    vec3 H = normalize(L + V);
    float spec = pow(max(dot(Nw, H), 0.0), 400.0) * 4.0 + pow(max(dot(Nw, H), 0.0), 60.0) * 0.25;
    vec3 water = mix(refr * vec3(0.94, 0.97, 1.0), refl, clamp(fresnel + 0.6 * tir, 0.0, 1.0))
                 + vec3(spec);
    // the contact line: water thins to nothing, a thin dark rim where the surface turns away
    float rim = smoothstep(0.25, 0.0, dot(Nw, V)) * 0.5;
    water *= 1.0 - rim;
    color = vec4(mix(surf, water, clamp(cov, 0.0, 1.0)), 1.0);
}
