"""The package version (pyproject.toml's project.version)."""

__version__ = "0.1.0"
