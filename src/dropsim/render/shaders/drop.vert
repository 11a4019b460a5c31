#version 330
// air droplets: a sphere stretched along its velocity into the streak a camera shutter of
// u_shutter seconds sees
uniform mat4 u_view_proj;
uniform float u_shutter;
in vec3 in_pos;          // unit sphere
in vec4 in_inst;         // xyz centre (world), w radius
in vec3 in_vel;          // m/s
out vec3 v_world;
out vec3 v_normal;
out float v_stretch;
void main() {
    vec3 step_ = in_vel * u_shutter;
    float len = length(step_);
    vec3 along = len > 1e-9 ? step_ / len : vec3(0.0, 1.0, 0.0);
    float side = dot(in_pos, along) >= 0.0 ? 0.5 : -0.5;
    vec3 w = in_inst.xyz + in_pos * in_inst.w + step_ * side;
    v_world = w;
    v_normal = in_pos;
    v_stretch = len / max(2.0 * in_inst.w, 1e-9);
    gl_Position = u_view_proj * vec4(w, 1.0);
}
