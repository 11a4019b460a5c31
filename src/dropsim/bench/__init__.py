"""``dropsim bench`` as a library: the paper's tables 2 and 3 (:mod:`.tables`: dropsim's rows,
texture-space SPH, 3D SPH through SPlisHSPlasH, and ``frame_scene``, the benchmark scene) and
figures 15 and 16 (:mod:`.figures`)."""
