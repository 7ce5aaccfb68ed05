"""sfbench core: registries, seeds, datasets, the CLI. Knows no task, policy or perturbation by name."""
import os

# Headless rendering without the user knowing about it: MuJoCo reads this at import time.
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

__version__ = "0.1.0"
