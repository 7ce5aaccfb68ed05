"""Moving the target object to a new table-plane position, with the validity rules every placement
perturbation shares: inside the task's workspace (and the task's own rules), and not intersecting
anything but the table (the robot included)."""
from __future__ import annotations

import numpy as np


def touching_others(env, name: str) -> bool:
    """Whether object ``name`` is in contact with any geom that is neither its own nor the table's."""
    model, data = env.model, env.data
    own = set(env.object_geom_ids(name).tolist())
    table = model.body("table").id
    for i in range(data.ncon):
        c = data.contact[i]
        g1, g2 = int(c.geom1), int(c.geom2)
        if (g1 in own) == (g2 in own):
            continue
        other = g2 if g1 in own else g1
        if model.geom_bodyid[other] != table:
            return True
    return False


def try_place(env, xy: np.ndarray, z: float, quat: np.ndarray) -> bool:
    """Put the target at (xy, z); True if the placement is valid (the object stays there either way)."""
    name = env.task.target_object
    if not env.task.placement_ok(env, xy):
        return False
    env.set_object_pose(name, np.array([xy[0], xy[1], z]), quat)
    return not touching_others(env, name)


def place_by_draws(env, draw, max_redraws: int, what: str) -> tuple[np.ndarray, int]:
    """Try ``draw(k) -> xy`` for k = 0, 1, ... until a valid placement; returns (xy, redraws)."""
    name = env.task.target_object
    pose = env.body_pose(name)
    for redraws in range(max_redraws + 1):
        xy = draw(redraws)
        if try_place(env, xy, pose[2], pose[3:]):
            return xy, redraws
    env.set_object_pose(name, pose[:3], pose[3:])
    raise RuntimeError(f"{what}: no valid placement for {name} in {max_redraws + 1} draws")
