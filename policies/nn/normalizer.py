"""Re-export: the normaliser lives in the core (``robustbench_sf.normalizer``)."""
from robustbench_sf.normalizer import MIN_RANGE, MinMaxNormalizer  # noqa: F401
