"""The bottom layer: file primitives every layer may use (atomic writes, image and JSON
readers and writers, safe names, regular-file checks, folder locks, memory checks)."""
