#version 330
uniform mat4 u_view_proj;
in vec3 in_pos;          // unit sphere
in vec4 in_inst;         // xyz centre (world), w radius
out vec3 v_world;
out vec3 v_normal;
void main() {
    vec3 w = in_inst.xyz + in_pos * in_inst.w;
    v_world = w;
    v_normal = in_pos;
    gl_Position = u_view_proj * vec4(w, 1.0);
}
