"""The version of pwl (one place; the package metadata, the CLI and run.json read it)."""
__version__ = "0.1.0"
