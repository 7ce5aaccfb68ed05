"""Example sfbench plugin package: see docs/plugins.md in the sfbench repository."""
