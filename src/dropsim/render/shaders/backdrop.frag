// what is behind everything, in perspective: a sky, and a checker floor (u_kind 0) with soft
// contact shadows under the bodies, or a wall facing the camera (u_kind 1, for lens tests:
// a checker, or black left / white right); u_kind 2 is the old flat screen-space checker;
// u_kind 3 a wet road that moves under a car (u_scroll).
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
uniform float u_scroll;       // road (u_kind 3): how far it has moved by, along -z (m)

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
    if (u_kind == 3 && d.y >= -1e-4) {
        // the road's far side: a dark line of trees along the horizon, its top uneven
        float az = atan(d.x, -d.z);
        float top = 0.016 + 0.007 * sin(az * 23.0) * sin(az * 7.3 + 1.0)
                    + 0.004 * sin(az * 61.0 + 2.0) + 0.003 * sin(az * 157.0 + 0.5)
                    + 0.002 * sin(az * 389.0);
        if (d.y < top) c = mix(vec3(0.12, 0.16, 0.12), c, 0.45);
    }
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
    } else if (u_kind == 3 && d.y < -1e-4) {
        // a wet two-lane road along z: asphalt, a dashed centre line at x = u_period,
        // solid edge lines, verges; it moves towards +z by u_scroll (the car drives to -z)
        float t = (u_floor_y - u_eye.y) / d.y;
        vec3 p = u_eye + t * d;
        float z = p.z - u_scroll;
        float x = p.x - u_period;
        float grain = fract(sin(dot(floor(vec2(p.x, z) * 40.0), vec2(12.9898, 78.233))) * 43758.5453);
        vec3 base = vec3(0.16, 0.165, 0.17) * (0.9 + 0.2 * grain);
        float dash = step(fract(z / 12.0), 0.25) * step(abs(x), 0.07);
        float edge = step(abs(abs(p.x - u_period) - 3.5), 0.08);
        base = mix(base, vec3(0.75, 0.75, 0.72), max(dash, edge));
        float verge = step(3.9, abs(p.x - u_period));
        base = mix(base, vec3(0.20, 0.26, 0.16), verge);
        // wet: a dull mirror of the sky, stronger at grazing angles
        float fres = 0.04 + 0.5 * pow(1.0 - abs(d.y), 5.0);
        vec3 lit = mix(base, sky(reflect(d, vec3(0.0, 1.0, 0.0))), fres * (1.0 - verge));
        float fog = 1.0 - exp(-t * 0.02);
        c = mix(lit, c, clamp(fog, 0.0, 0.92));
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
