"""The dynfm version, in a module of its own so that any layer can stamp it (manifests, results
records, the build key) without importing the package's lazy public API in ``dynfm/__init__.py``."""

__version__ = "0.1.0"
