"""The version of hcmpc (one place; the package and every hash of a run read it)."""

__version__ = "0.1.0"
