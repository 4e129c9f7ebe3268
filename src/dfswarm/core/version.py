"""The package's version, in the lowest layer so that every layer may read it (the output
files record it) without importing the root package."""

__version__ = "0.1.0"
