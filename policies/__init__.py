"""Built-in policies."""
import robustbench_sf  # noqa: F401  (headless rendering defaults)
