// what is behind everything, in perspective: a sky, and a checker floor (u_kind 0) with soft
// contact shadows under the bodies, or a wall facing the camera (u_kind 1, for lens tests:
// a checker, or black left / white right); u_kind 2 is the old flat screen-space checker.
// Writes the world position of what it shows (w = 1, 0 for sky) for the water's refraction.
in vec2 v_uv;
layout(location = 0) out vec4 color;
layout(location = 1) out vec4 wpos;
uniform vec2 u_size;
uniform mat4 u_inv_view_proj;
uniform vec3 u_eye;
uniform int u_kind;
uniform float u_floor_y;
uniform vec4 u_wall;          // plane n.x = d: xyz normal, w offset
uniform vec3 u_wall_x;        // the wall's horizontal axis
uniform int u_pattern;        // 0 checker, 1 split (black where x < 0)
uniform float u_period;
uniform int u_n_shadows;
uniform vec4 u_shadows[8];    // x, z, radius, strength

float checker(vec2 p) { return mod(floor(p.x / u_period) + floor(p.y / u_period), 2.0); }

void main() {
    vec4 a = u_inv_view_proj * vec4(v_uv * 2.0 - 1.0, -1.0, 1.0);
    vec4 b = u_inv_view_proj * vec4(v_uv * 2.0 - 1.0, 1.0, 1.0);
    vec3 d = normalize(b.xyz / b.w - a.xyz / a.w);
    wpos = vec4(0.0);
    if (u_kind == 2) {
        vec2 px = v_uv * u_size;
        float c = mod(floor(px.x / 24.0) + floor(px.y / 24.0), 2.0);
        vec3 s = mix(vec3(0.80, 0.86, 0.95), vec3(0.35, 0.50, 0.75), v_uv.y);
        color = vec4(mix(mix(vec3(0.25), vec3(0.75), c), s, smoothstep(0.30, 0.36, v_uv.y)), 1.0);
        return;
    }
    vec3 c = sky(d);
    if (u_kind == 0 && d.y < -1e-4) {
        float t = (u_floor_y - u_eye.y) / d.y;
        vec3 p = u_eye + t * d;
        float k = checker(p.xz);
        vec3 base = mix(vec3(0.30, 0.31, 0.33), vec3(0.62, 0.62, 0.60), k);
        float shade = 1.0;
        for (int i = 0; i < u_n_shadows; ++i) {
            vec2 q = (p.xz - u_shadows[i].xy) / max(u_shadows[i].z, 1e-6);
            shade *= 1.0 - u_shadows[i].w * exp(-1.6 * dot(q, q));
        }
        float sun = max(normalize(u_light).y, 0.0);
        vec3 lit = base * (0.35 + 0.65 * sun) * shade;
        float fog = 1.0 - exp(-t * 0.08 / max(u_period * 10.0, 1e-3));
        c = mix(lit, c, clamp(fog, 0.0, 0.85));
        wpos = vec4(p, 1.0);
    } else if (u_kind == 1) {
        float den = dot(u_wall.xyz, d);
        if (abs(den) > 1e-6) {
            float t = (u_wall.w - dot(u_wall.xyz, u_eye)) / den;
            if (t > 0.0) {
                vec3 p = u_eye + t * d;
                float x = dot(p, u_wall_x);
                float y = p.y;
                float v = u_pattern == 1 ? step(0.0, x) : checker(vec2(x, y));
                c = vec3(v);
                wpos = vec4(p, 1.0);
            }
        }
    }
    color = vec4(tone(c), 1.0);
}
