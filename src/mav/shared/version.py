"""The version of mav, written into every individual file (one home, importable by the shared model)."""

__version__ = "0.2.0"
