"""Files above the scene (layer 5): ``export`` (the bake's textures), ``scenefile`` (TOML
scenes), ``builtins`` (the built-in scenes), ``layout`` (every file name of a run folder),
``writers`` (the output registry), ``records`` (per-frame records), ``run`` (run folders,
checkpoints, resume), ``state`` (checkpoint files) and ``info``. The file primitives they use
are in :mod:`dropsim.base`. This package imports nothing eagerly."""
