"""Bundled scenario files (``scenario1.toml``, ``scenario2.toml``)."""
