"""Helpers with no benchmark concept: atomic writes, input checks, progress bars, versions, provenance."""
