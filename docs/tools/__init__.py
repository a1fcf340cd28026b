"""Generators of the documentation's pictures and tables (``python -m docs.tools.NAME``); not shipped."""
