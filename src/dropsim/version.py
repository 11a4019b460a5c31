"""The package version, in one place (the manifest, the atlas cache key and the CLI read it)."""

__version__ = "0.1.0"
