"""Built-in tasks. Each module registers one task in ``robustbench_sf.registry.TASKS``."""
import robustbench_sf  # noqa: F401  (sets MUJOCO_GL=egl before robosuite/mujoco are imported)
