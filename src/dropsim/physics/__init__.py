"""Layer 2, physics: the device model and its packing, the droplet pool, the shape law, forces,
the triangle walk and seam crossing, the surface and air steps, conversions, evaporation,
trails and coalescence. Each law is a numpy function beside its ``wp.func`` twin; each stage's
launch wrapper sits beside its kernel."""
