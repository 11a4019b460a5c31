// The deforming body's update's uniform (included by deform_*.wgsl; not a program itself).
//
//   U: n (the invocations: faces, corners or seam half-edges of the body), fo, ho (where the
//      body's rows of faces and of border half-edges start in the surface tables), n_verts,
//      cos_crease (the cosine of the crease angle: faces further apart do not share normals)
// The tables the programs share (32-bit words, ints as their bits):
//   fixed: 8 words a face of the body: its vertices (3), 0, the inverse of its uv edge
//          matrix [uv1 - uv0, uv2 - uv0] (4, row-major)
//   csr: the corners about each vertex: vstart (n_verts + 1), then the corners (3 f + c of
//        the body's own faces), vertex by vertex
//   scratch: 4 words a face: its area, its corners' angles (3)
//   S: 9 words a face (deform_tensor) or a corner (deform_average): a 3D tensor, row-major
struct U { n: u32, fo: u32, ho: u32, n_verts: u32, cos_crease: f32, _a: u32, _b: u32, _c: u32, }

// the normal of face g of the surface tables (every program that includes this declares
// `faces`)
fn face_normal(g: u32) -> vec3<f32> {
    return vec3<f32>(faces[36u * g], faces[36u * g + 1u], faces[36u * g + 2u]);
}
