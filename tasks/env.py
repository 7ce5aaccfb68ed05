"""SfEnv: one task in a robosuite scene, seen through one fast camera.

Observation (dict of numpy arrays):
    image        uint8 (H, W, 3) upright RGB from ``config.camera``.
    state        float32 (7,): eef position (m, world), eef rotation vector relative to the
                 nominal down-pointing frame (rad, see ``robustbench_sf.tasks.rotations``), gripper opening (m).
  privileged (never for a policy at evaluation time; the runner strips them):
    target_mask  bool (H, W): pixels of the target object, from the renderer's segmentation.
    object_poses float32 (n_objects, 7): position (m) + quaternion (w, x, y, z) per scene object.
Action: float32 (7,): absolute target eef position (m, world), target rotation vector relative to
the nominal frame (rad), gripper command (-1 open .. +1 closed). Executed by robosuite's OSC_POSE.
"""
from __future__ import annotations

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

import robustbench_sf  # noqa: F401  (sets MUJOCO_GL before mujoco is imported)
from robustbench_sf.api import ACTION_DIM, STATE_DIM  # noqa: E402,F401  (defined once, in the core)
from robustbench_sf.tasks.base import Task  # noqa: E402
from robustbench_sf.tasks.render import Camera, apply_fast_visuals  # noqa: E402
from robustbench_sf.tasks.rotations import to_rel_rotvec, to_world_rotvec  # noqa: E402
from robustbench_sf.tasks.scene import BACKGROUND_MATERIALS, TABLE_TOP_Z, TableScene  # noqa: E402

PRIVILEGED_KEYS = ("target_mask", "object_poses")

#: Panda joint configuration at reset (rad): robosuite's default pose, eef ~0.2 m above the table.
HOME_QPOS = np.array([0.0, 0.19634954, 0.0, -2.61799388, 0.0, 2.94159265, 0.78539816])


class SfEnv:
    """A task's scene with the sfbench observation/action contract. Reset with an explicit Generator."""

    def __init__(self, task: Task, image_size: int | None = None):
        self.task = task
        self.config = task.config
        size = image_size or self.config.image_size
        self.objects = list(task.build_objects())
        markers = list(task.build_markers())
        self.scene = TableScene(self.objects, markers, control_freq=self.config.control_freq, horizon=10**6)
        self.model: mujoco.MjModel = self.scene.sim.model._model
        self.data: mujoco.MjData = self.scene.sim.data._data
        for obs in self.scene._observables.values():  # we read state directly; skip robosuite's sensors
            obs.set_enabled(False)
            obs.set_active(False)
        apply_fast_visuals(self.model)
        self._render_state: np.ndarray | None = None
        self.track_render_state = False
        """While True, every physics substep notes the state it starts from (``render_state``)."""
        self._wrap_step1()
        self.camera = Camera(self.model, self.data, self.config.camera, size, size)
        robot = self.scene.robots[0]
        self.robot = robot
        self._eef_site = robot.eef_site_id["right"]
        self._arm_qpos = np.array(robot._ref_joint_pos_indexes)
        self._finger_qpos = np.array(robot._ref_gripper_joint_pos_indexes["right"])
        self._objects = {obj.name: obj for obj in self.objects}
        self._target_geoms = self.object_geoms(task.target_object)
        tabletop = ["table", *(m.get("name") for m in markers if m.get("name"))]  # what sits on the table
        self._table_bodies = np.array([self.model.body(b).id for b in tabletop], dtype=np.int32)
        self._table_body_z = self.model.body_pos[self._table_bodies, 2].copy()
        self.table_shift = 0.0
        self.extra_geoms: list[dict] = []
        """Visual-only geoms every camera draws (``set_extra_geoms``), e.g. distractors; none by default."""
        self.camera.extra_geoms = self.extra_geoms
        """How far (m) the table top and the task's markers stand above their built height (``shift_table``)."""
        self.t = 0

    def model_xml(self) -> str:
        """The MJCF of the scene as built (robosuite's model XML; what robomimic calls ``model_file``)."""
        return self.scene.model.get_xml()

    # ----- episode control -------------------------------------------------------------
    def reset(self, rng: np.random.Generator, arm_qpos: np.ndarray | None = None) -> dict:
        """Soft reset: arm to ``arm_qpos`` (default HOME_QPOS), objects placed by the task from ``rng``."""
        self.scene.reset()
        self.set_arm_qpos(HOME_QPOS if arm_qpos is None else arm_qpos)
        self.scene_params = self.task.reset_scene(self, rng)
        self._forward()
        self.t = 0
        return self.observe()

    def step(self, action: np.ndarray, privileged: bool = True) -> dict:
        """Apply one action (7,) for one control step and return the new observation."""
        self.apply(action)
        return self.observe(privileged)

    def apply(self, action: np.ndarray) -> None:
        """Physics and controller for one control step, no rendering."""
        action = np.asarray(action, dtype=float)
        cmd = np.concatenate([action[:3], to_world_rotvec(action[3:6]), np.clip(action[6:7], -1.0, 1.0)])
        self.scene.step(cmd)
        self.t += 1

    def observe(self, privileged: bool = True) -> dict:
        """The observation dict (see module docstring); privileged fields only if asked."""
        image, mask = self.camera.render(self._target_geoms if privileged else None)
        obs = {"image": image, "state": self.state()}
        if privileged:
            obs["target_mask"] = mask
            obs["object_poses"] = np.stack([self.body_pose(name) for name in self._objects]).astype(np.float32)
        return obs

    def is_success(self) -> bool:
        return bool(self.task.is_success(self))

    def _forward(self) -> None:
        """Recompute kinematics from the current state (they now match it: see ``render_state``)."""
        mujoco.mj_forward(self.model, self.data)
        self._render_state = None

    def _wrap_step1(self) -> None:
        """robosuite steps physics as mj_step1 (kinematics of the state it starts from) then
        mj_step2 (integration), so after a control step the kinematics a render uses belong to the
        state *before* the last substep's integration. Note that state when tracking."""
        sim, step1 = self.scene.sim, self.scene.sim.step1

        def tracked_step1():
            if self.track_render_state:
                self._render_state = self.sim_state()
            step1()

        sim.step1 = tracked_step1

    def render_state(self) -> np.ndarray:
        """(S,) the physics state whose kinematics the next ``observe`` renders: after a control
        step (with ``track_render_state`` on) the state the last substep started from, otherwise
        the current state. ``set_sim_state`` of it re-renders the same image bit for bit."""
        return self.sim_state() if self._render_state is None else self._render_state.copy()

    SIM_STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS
    """What ``sim_state`` holds: simulation time, qpos, qvel, actuator and plugin state."""

    def sim_state(self) -> np.ndarray:
        """(S,) float64 MuJoCo physics state (``mj_getState``, mjSTATE_FULLPHYSICS): enough to
        re-render the scene exactly as it was (``set_sim_state``)."""
        out = np.empty(mujoco.mj_stateSize(self.model, self.SIM_STATE))
        mujoco.mj_getState(self.model, self.data, out, self.SIM_STATE)
        return out

    def set_sim_state(self, state: np.ndarray) -> None:
        """Restore a ``sim_state`` and recompute kinematics (no physics step)."""
        mujoco.mj_setState(self.model, self.data, np.asarray(state, dtype=np.float64), self.SIM_STATE)
        self._forward()

    def is_unstable(self) -> bool:
        """MuJoCo flagged a bad acceleration, or the state is no longer finite."""
        bad_qacc = self.data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number > 0
        return bool(bad_qacc or not np.all(np.isfinite(self.data.qpos)))

    VIEW_SIZE = 256
    """Side (px) of ``view``: what a person watches in a video, whatever the policy's input size."""

    def view(self, mark: bool = False) -> np.ndarray:
        """uint8 (VIEW_SIZE, VIEW_SIZE, 3): the policy's camera rendered at a viewing size (a second
        renderer, made on first use; the policy's images are untouched). ``mark``: a red border, for
        the step at which a mid-rollout perturbation acted."""
        if getattr(self, "_view_camera", None) is None:
            self._view_camera = Camera(self.model, self.data, self.config.camera, self.VIEW_SIZE, self.VIEW_SIZE)
            self._view_camera.extra_geoms = self.extra_geoms
        image, _ = self._view_camera.render(None)
        if mark:
            image = image.copy()
            image[:6], image[-6:], image[:, :6], image[:, -6:] = (220, 30, 30), (220, 30, 30), (220, 30, 30), \
                (220, 30, 30)
        return image

    def close(self) -> None:
        self.camera.close()
        if getattr(self, "_view_camera", None) is not None:
            self._view_camera.close()
        self.scene.close()

    # ----- robot ------------------------------------------------------------------------
    def state(self) -> np.ndarray:
        """float32 (7,): eef position (m), relative rotation vector (rad), gripper opening (m)."""
        return np.concatenate([self.eef_pos(), to_rel_rotvec(self.eef_rot()), [self.gripper_width()]]).astype(
            np.float32)

    def eef_pos(self) -> np.ndarray:
        return self.data.site_xpos[self._eef_site].copy()

    def eef_rot(self) -> np.ndarray:
        return self.data.site_xmat[self._eef_site].reshape(3, 3).copy()

    def gripper_width(self) -> float:
        q = self.data.qpos[self._finger_qpos]
        return float(q[0] - q[1])

    def arm_qpos(self) -> np.ndarray:
        return self.data.qpos[self._arm_qpos].copy()

    def set_arm_qpos(self, qpos: np.ndarray) -> None:
        """Teleport the arm joints (rad), zero their velocities and re-aim the controller there."""
        self.data.qpos[self._arm_qpos] = qpos
        self.data.qvel[self._arm_qpos] = 0.0
        self._forward()
        controller = self.robot.composite_controller
        for part in controller.part_controllers.values():
            part.update(force=True)
        controller.reset()

    def arm_joint_limits(self) -> np.ndarray:
        """(7, 2) joint ranges (rad)."""
        ids = [self.model.jnt_qposadr.tolist().index(a) for a in self._arm_qpos]
        return self.model.jnt_range[ids].copy()

    # ----- appearance -------------------------------------------------------------------
    def background_textures(self) -> dict[str, int]:
        """Arena material name -> id of its RGB texture (floor, walls, table): the background."""
        role = int(mujoco.mjtTextureRole.mjTEXROLE_RGB)
        return {name: int(self.model.mat_texid[self.model.material(name).id, role]) for name in BACKGROUND_MATERIALS}

    def texture_view(self, texid: int) -> np.ndarray:
        """Writable (H, W, C) uint8 view of texture ``texid`` in ``model.tex_data``."""
        m = self.model
        h, w, c = m.tex_height[texid], m.tex_width[texid], m.tex_nchannel[texid]
        return m.tex_data[m.tex_adr[texid]: m.tex_adr[texid] + h * w * c].reshape(h, w, c)

    # ----- objects ----------------------------------------------------------------------
    def object(self, name: str):
        return self._objects[name]

    def body_pose(self, name: str) -> np.ndarray:
        """(7,) world position (m) + quaternion (w, x, y, z) of object ``name``'s root body."""
        bid = self.model.body(self._objects[name].root_body).id
        return np.concatenate([self.data.xpos[bid], self.data.xquat[bid]])

    def set_object_pose(self, name: str, pos: np.ndarray, quat: np.ndarray | None = None) -> None:
        """Teleport a free-jointed object (m, wxyz quaternion) and zero its velocity."""
        bid = self.model.body(self._objects[name].root_body).id
        jid = self.model.body_jntadr[bid]
        if jid < 0 or self.model.jnt_type[jid] != mujoco.mjtJoint.mjJNT_FREE:
            raise ValueError(f"object {name!r} has no free joint on its root body")
        adr, vadr = self.model.jnt_qposadr[jid], self.model.jnt_dofadr[jid]
        if quat is None:
            quat = self.data.qpos[adr + 3: adr + 7].copy()
        self.data.qpos[adr: adr + 7] = np.concatenate([pos, quat])
        self.data.qvel[vadr: vadr + 6] = 0.0
        self._forward()

    def set_extra_geoms(self, geoms: list[dict]) -> None:
        """Draw ``geoms`` (``Camera.add_extra_geoms``'s dicts) in every frame from now on, in the
        policy's images and the videos alike; ``[]`` removes them. They have no physics."""
        self.extra_geoms[:] = list(geoms)  # one list, shared by every camera of this env

    def table_top_z(self) -> float:
        """World z (m) of the table surface: ``TABLE_TOP_Z`` plus ``table_shift``."""
        return TABLE_TOP_Z + self.table_shift

    def shift_table(self, dz: float) -> None:
        """Stand the table (and the task's markers on it) ``dz`` m above its built height, the robot
        base where it is; objects placed after this (``rest_height``) rest on the moved top. Always
        from the built height (never compounding); 0 restores the model exactly."""
        self.table_shift = float(dz)
        self.model.body_pos[self._table_bodies, 2] = self._table_body_z + self.table_shift

    def rest_height(self, name: str) -> float:
        """World z (m) of object ``name``'s root body when it rests on the table top."""
        return self.table_top_z() - float(self._objects[name].bottom_offset[2])

    def object_geom_ids(self, name: str) -> np.ndarray:
        """Ids of every geom (collision and visual) of object ``name``."""
        obj = self._objects[name]
        return np.array([self.model.geom(g).id for g in obj.contact_geoms + obj.visual_geoms], dtype=np.int32)

    def object_geoms(self, name: str) -> np.ndarray:
        """Ids of the visual (rendered) geoms of object ``name``."""
        obj = self._objects[name]
        return np.array([self.model.geom(g).id for g in obj.visual_geoms], dtype=np.int32)

    def joint_qpos(self, joint: str) -> float:
        return float(self.data.qpos[self.model.joint(joint).qposadr[0]])

    def set_joint_qpos(self, joint: str, value: float) -> None:
        j = self.model.joint(joint)
        self.data.qpos[j.qposadr[0]] = value
        self.data.qvel[j.dofadr[0]] = 0.0
