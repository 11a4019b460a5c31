"""Files. ``io.files`` (atomic writes, PNG/EXR/JSON) is the bottom layer, used by everything;
``export`` (the bake's textures), ``scenefile`` (TOML scenes, built-ins), ``run`` (run folders,
resume) and ``info`` sit above the scene (layer 5). This package imports nothing eagerly."""
