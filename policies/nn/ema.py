"""Re-export: the EMA lives in the core (``robustbench_sf.train.ema``)."""
from robustbench_sf.train.ema import EMA  # noqa: F401
