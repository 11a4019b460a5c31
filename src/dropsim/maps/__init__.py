"""Layer 3, maps: the painter (splat, liquid bridges, normal maps, wetness, the gutter across
seams). A painter takes an atlas, a material and the pool, never a scene's internals."""
