"""modsyn-printed-kit: an example third-party plugin package for modsyn (see modsyn's docs/plugins.md)."""

__version__ = "0.1.0"
