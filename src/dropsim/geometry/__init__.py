"""Layer 1, geometry: meshes, built-in shapes, loading, UV rasterisation, the baked atlas (with
its jump map), BVH queries and rigid transforms. Imports only backend, params and base."""
