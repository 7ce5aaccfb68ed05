"""Re-export: the normaliser lives in the core (``robustbench_sf.train.normalizer``)."""
from robustbench_sf.train.normalizer import MIN_RANGE, MinMaxNormalizer  # noqa: F401
