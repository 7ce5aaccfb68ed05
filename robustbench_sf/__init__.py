"""sfbench core: registries, seeds, datasets, the CLI. Knows no task, policy or perturbation by name."""
import logging
import os

# Headless rendering without the user knowing about it: MuJoCo reads this at import time.
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

# robosuite warns at import about optional extras we do not use (private macros, robosuite_models,
# mink IK); a filter on its logger (robosuite resets the level itself) keeps errors only.
if not os.environ.get("SFBENCH_VERBOSE"):
    logging.getLogger("robosuite_logs").addFilter(lambda record: record.levelno >= logging.ERROR)

__version__ = "0.1.0"
