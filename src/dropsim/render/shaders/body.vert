#version 330
uniform mat4 u_model;
uniform mat4 u_view_proj;
in vec3 in_pos;
in vec3 in_normal;
in vec4 in_tangent;   // xyz: T = dP/du in the face plane, w: bitangent sign (B towards dP/dv)
in vec2 in_uv;
out vec3 v_world;
out vec3 v_normal;
out vec4 v_tangent;
out vec2 v_uv;
void main() {
    vec4 w = u_model * vec4(in_pos, 1.0);
    mat3 r = mat3(u_model);
    v_world = w.xyz;
    v_normal = r * in_normal;
    v_tangent = vec4(r * in_tangent.xyz, in_tangent.w);
    v_uv = in_uv;
    gl_Position = u_view_proj * w;
}
