"""Re-export: the EMA lives in the core (``robustbench_sf.ema``)."""
from robustbench_sf.ema import EMA  # noqa: F401
