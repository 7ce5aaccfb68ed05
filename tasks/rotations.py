"""The action/state rotation representation.

Orientations are rotation vectors (axis * angle, radians) of ``R_REF.T @ R`` where ``R`` is the
end-effector site's world rotation and ``R_REF`` the nominal "gripper pointing straight down,
fingers opening along world y" frame. Near the nominal pose the vector is small and smooth (plain
world-frame axis-angle sits at angle pi there, where it flips sign), which suits learning.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from robustbench_sf.api import EEF_NOMINAL_FRAME as R_REF  # noqa: E402  (the core's state convention)


def to_rel_rotvec(world_rot: np.ndarray) -> np.ndarray:
    """World rotation matrix (3, 3) -> rotation vector (3,) relative to R_REF, radians."""
    return Rotation.from_matrix(R_REF.T @ world_rot).as_rotvec()


def to_world_rotvec(rel_rotvec: np.ndarray) -> np.ndarray:
    """Rotation vector relative to R_REF (3,) -> world-frame rotation vector (3,) for robosuite's OSC."""
    return Rotation.from_matrix(R_REF @ Rotation.from_rotvec(rel_rotvec).as_matrix()).as_rotvec()


def yaw_rotvec(yaw: float) -> np.ndarray:
    """Relative rotation vector for a rotation of ``yaw`` radians about the world z axis."""
    # Rotating about world z after R_REF equals rotating about the site's -z: R_REF^T Rz R_REF = Rz(-yaw).
    return np.array([0.0, 0.0, -yaw])
