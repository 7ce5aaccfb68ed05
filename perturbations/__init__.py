"""Built-in perturbations."""
import robustbench_sf  # noqa: F401  (headless rendering defaults)
