"""A thin runtime over one compiled scene: state access, control targets, stepping, rendering.

The Gymnasium env, the executor and the data generator's physical validation all drive the
robot through this one class, so there is a single place where joint targets, gripper commands
and recorded quantities are defined.
"""

from __future__ import annotations

import mujoco
import numpy as np
import trimesh

from h2g_bench._gl import require_gl
from h2g_bench.grippers import G1_FINGER_RANGE
from h2g_bench.sim.robot import ARMS, ROBOT_ROOT_BODY, TORSO_JOINTS, RobotNames, home_qpos
from h2g_bench.sim.scene import GHOST_BODY, OBJECT_BODY, RENDER_SIZE, build_scene, compile_scene
from h2g_bench.sim.scene_constants import CONTROL_DT, PHYSICS_DT

SEGMENTATION_CLASSES = {"other": 0, "table": 1, "robot": 2, "object": 3}
GHOST_GROUP = 2  # the geom group of the target ghost (scene.py)


class Simulation:
    def __init__(self, mesh: trimesh.Trimesh | None = None, object_pose: np.ndarray | None = None,
                 target_pose: np.ndarray | None = None):
        self.mjcf_root = build_scene(mesh, object_pose, target_pose)
        self.model = compile_scene(self.mjcf_root)
        self.data = mujoco.MjData(self.model)
        self.n_substeps = int(round(CONTROL_DT / PHYSICS_DT))
        self.has_object = mesh is not None
        self._object_pose0 = None if object_pose is None else np.asarray(object_pose, float).copy()
        m = self.model
        self.names = {arm: RobotNames(arm) for arm in ARMS}
        self.qadr = {arm: np.array([m.joint(j).qposadr[0] for j in self.names[arm].joints]) for arm in ARMS}
        self.dadr = {arm: np.array([m.joint(j).dofadr[0] for j in self.names[arm].joints]) for arm in ARMS}
        self.act = {arm: np.array([m.actuator(a).id for a in self.names[arm].actuators]) for arm in ARMS}
        # the same addresses as slices where they are consecutive (they are in the R1 Lite's MJCF): the
        # per-step reads and writes then cost a view, not a gather (issue 21)
        self._qpos_at = {arm: _as_slice(self.qadr[arm]) for arm in ARMS}
        self._qvel_at = {arm: _as_slice(self.dadr[arm]) for arm in ARMS}
        self._ctrl_at = {arm: _as_slice(self.act[arm]) for arm in ARMS}
        self.grip_act = {arm: m.actuator(self.names[arm].gripper_actuator).id for arm in ARMS}
        self.finger_adr = {arm: m.joint(self.names[arm].fingers[0]).qposadr[0] for arm in ARMS}
        self.tcp_site = {arm: m.site(self.names[arm].tcp_site).id for arm in ARMS}
        self.pad_geoms = {arm: {m.geom(g).id for g in self.names[arm].finger_geoms} for arm in ARMS}
        self.torso_act = [m.actuator(f"{j[0]}_act").id for j in TORSO_JOINTS]
        self.obj_body = m.body(OBJECT_BODY).id if self.has_object else -1
        self.obj_qadr = m.joint("object_free").qposadr[0] if self.has_object else -1
        self.ghost_mocap = m.body(GHOST_BODY).mocapid[0] if target_pose is not None else -1
        self.obj_geoms = (
            {g for g in range(m.ngeom) if m.geom_bodyid[g] == self.obj_body and m.geom_contype[g]}
            if self.has_object else set()
        )
        self._obj_geom_mask = np.zeros(m.ngeom, dtype=bool)
        self._obj_geom_mask[list(self.obj_geoms)] = True
        self._renderer: mujoco.Renderer | None = None
        self._sensor_renderers: dict[tuple[int, int], mujoco.Renderer] = {}
        self._geom_class: np.ndarray | None = None
        self.reset()

    # ------------------------------------------------------------------------------ state
    def set_episode_poses(self, object_pose: np.ndarray, target_pose: np.ndarray | None) -> None:
        """Reuse this compiled scene for another episode of the same object: move the object's start
        and the target ghost, recompute the model's pose-dependent constants, reset.

        Compiling the MJCF is most of a reset's cost; what depends on the poses in a compiled model is
        the object's qpos0 (and spring reference), the two bodies' frames and what ``mj_setConst``
        derives from qpos0 (invweights, mean inertia). Everything the dynamics read then equals a
        fresh compile's, bit for bit (tested); only ``stat.center``/``meansize`` (the free camera) and
        the massless ghost's inertial frame keep the first episode's values.
        """
        from h2g_bench.geometry import matrix_to_quat

        m = self.model
        if self.has_object:
            b, a = self.obj_body, self.obj_qadr
            m.body_pos[b], m.body_quat[b] = object_pose[:3, 3], matrix_to_quat(object_pose[:3, :3])
            for q in (m.qpos0, m.qpos_spring):
                q[a : a + 3], q[a + 3 : a + 7] = object_pose[:3, 3], matrix_to_quat(object_pose[:3, :3])
            self._object_pose0 = np.asarray(object_pose, float).copy()
        if target_pose is not None and self.ghost_mocap >= 0:
            g = m.body(GHOST_BODY).id
            m.body_pos[g], m.body_quat[g] = target_pose[:3, 3], matrix_to_quat(target_pose[:3, :3])
        mujoco.mj_setConst(m, self.data)
        self.reset()

    def reset(self) -> None:
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        home = home_qpos()
        for name, v in home.items():
            d.qpos[m.joint(name).qposadr[0]] = v
        for (jname, *_), aid in zip(TORSO_JOINTS, self.torso_act):
            d.ctrl[aid] = home[jname]
        for arm in ARMS:
            d.ctrl[self.act[arm]] = d.qpos[self.qadr[arm]]
            d.ctrl[self.grip_act[arm]] = G1_FINGER_RANGE
        if self.has_object:
            self.set_object_pose(self._object_pose0)
        mujoco.mj_forward(m, d)

    def set_object_pose(self, T: np.ndarray) -> None:
        from h2g_bench.geometry import matrix_to_quat

        a = self.obj_qadr
        self.data.qpos[a : a + 3] = T[:3, 3]
        self.data.qpos[a + 3 : a + 7] = matrix_to_quat(T[:3, :3])
        self.data.qvel[self.model.jnt_dofadr[self.model.joint("object_free").id] :][:6] = 0.0

    def get_state(self) -> np.ndarray:
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        out = np.empty(mujoco.mj_stateSize(self.model, spec))
        mujoco.mj_getState(self.model, self.data, out, spec)
        return out

    def set_state(self, state: np.ndarray) -> None:
        mujoco.mj_setState(self.model, self.data, state, mujoco.mjtState.mjSTATE_INTEGRATION)
        mujoco.mj_forward(self.model, self.data)

    # ------------------------------------------------------------------------------ control
    def set_arm_target(self, arm: str, q: np.ndarray) -> None:
        self.data.ctrl[self._ctrl_at[arm]] = q

    def arm_target(self, arm: str) -> np.ndarray:
        return self.data.ctrl[self.act[arm]].copy()

    def set_gripper(self, arm: str, opening: float) -> None:
        """opening ∈ [0, 1]: 0 = close (squeeze with the force limit), 1 = fully open (100 mm)."""
        # min/max, not np.clip: the same value (NaN passes through both), 5 µs less on every step
        self.data.ctrl[self.grip_act[arm]] = min(max(float(opening), 0.0), 1.0) * G1_FINGER_RANGE

    def step(self, n: int | None = None) -> None:
        mujoco.mj_step(self.model, self.data, nstep=self.n_substeps if n is None else n)

    # ------------------------------------------------------------------------------ readouts
    def arm_qpos(self, arm: str) -> np.ndarray:
        return self.data.qpos[self._qpos_at[arm]].copy()

    def arm_qvel(self, arm: str) -> np.ndarray:
        return self.data.qvel[self._qvel_at[arm]].copy()

    def gripper_width(self, arm: str) -> float:
        """Opening between the pads (m)."""
        return float(2.0 * self.data.qpos[self.finger_adr[arm]] - 0.0031)

    def tcp_pose(self, arm: str) -> np.ndarray:
        pos, mat = self.tcp_frame(arm)
        return _pose(mat, pos)

    def tcp_frame(self, arm: str) -> tuple[np.ndarray, np.ndarray]:
        """The TCP's position and row-major rotation 9-vector: views of the physics' arrays, valid until
        the next step (observations are built from them without a 4×4 pose)."""
        sid = self.tcp_site[arm]
        return self.data.site_xpos[sid], self.data.site_xmat[sid]

    def object_frame(self) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`tcp_frame` of the object's body."""
        b = self.obj_body
        return self.data.xpos[b], self.data.xmat[b]

    def object_pose(self) -> np.ndarray:
        pos, mat = self.object_frame()
        return _pose(mat, pos)

    def object_in_contact_with_fingers(self, arm: str) -> int:
        """How many of ``arm``'s two finger pads touch the object (0, 1 or 2)."""
        if not self.data.ncon:
            return 0
        # the contact pairs read at once (a Python loop over data.contact took 10 µs with 12 contacts, this
        # 4 µs; np.isin took 21 µs): the geoms that touch an object geom, among the arm's finger pads
        g = self.data.contact.geom
        a, b = g[:, 0], g[:, 1]
        pads, on_obj = self.pad_geoms[arm], self._obj_geom_mask
        return len(pads.intersection(b[on_obj[a]].tolist()) | pads.intersection(a[on_obj[b]].tolist()))

    # ------------------------------------------------------------------------------ render
    def render(self, camera: str = "third_person", width: int = RENDER_SIZE[0], height: int = RENDER_SIZE[1]) -> np.ndarray:
        require_gl()
        if self._renderer is None or (self._renderer.width, self._renderer.height) != (width, height):
            self.close_renderer()
            self._renderer = mujoco.Renderer(self.model, height=height, width=width)
        # Rendering reads the state only; it must not touch data (tested).
        self._renderer.update_scene(self.data, camera=camera)
        return self._renderer.render().copy()

    def render_sensor(self, camera: str, width: int, height: int, *, show_target: bool,
                      segmentation: bool = False) -> dict[str, np.ndarray]:
        """One camera's RGB (uint8), depth (float32, metres along the optical axis), optionally the
        segmentation class per pixel (SEGMENTATION_CLASSES), and its OpenCV intrinsics K and pose
        T_world_cam at this instant (wrist cameras move). The target ghost is drawn only with
        ``show_target`` (it is the answer)."""
        require_gl()
        r = self._sensor_renderer(width, height)
        opt = mujoco.MjvOption()
        opt.geomgroup[GHOST_GROUP] = int(show_target)
        r.update_scene(self.data, camera=camera, scene_option=opt)
        out = {"rgb": r.render().copy()}
        r.enable_depth_rendering()
        r.update_scene(self.data, camera=camera, scene_option=opt)
        out["depth"] = r.render().astype(np.float32)[..., None]
        r.disable_depth_rendering()
        if segmentation:
            r.enable_segmentation_rendering()
            r.update_scene(self.data, camera=camera, scene_option=opt)
            ids = r.render()
            r.disable_segmentation_rendering()
            geom = np.where(ids[..., 1] == mujoco.mjtObj.mjOBJ_GEOM, ids[..., 0], -1)
            cls = np.where(geom >= 0, self._geom_classes()[np.maximum(geom, 0)], 0)
            out["segmentation"] = cls.astype(np.int16)[..., None]
        cam = self.model.camera(camera).id
        R_mj = self.data.cam_xmat[cam].reshape(3, 3)
        T = np.eye(4)
        T[:3, :3] = R_mj @ np.diag([1.0, -1.0, -1.0])  # MuJoCo camera (−z forward, y up) → OpenCV (z forward, y down)
        T[:3, 3] = self.data.cam_xpos[cam]
        fy = 0.5 * height / np.tan(np.radians(self.model.cam_fovy[cam]) / 2)
        out["K"] = np.array([[fy, 0, width / 2], [0, fy, height / 2], [0, 0, 1.0]])
        out["T_world_cam"] = T
        return out

    def _sensor_renderer(self, width: int, height: int) -> mujoco.Renderer:
        key = (width, height)
        if key not in self._sensor_renderers:
            self._sensor_renderers[key] = mujoco.Renderer(self.model, height=height, width=width)
        return self._sensor_renderers[key]

    def _geom_classes(self) -> np.ndarray:
        """Per geom: 3 object, 2 robot, 1 table, 0 anything else (the ghost, the floor)."""
        if self._geom_class is None:
            m = self.model
            robot_root = m.body(ROBOT_ROOT_BODY).id
            cls = np.zeros(m.ngeom, dtype=np.int16)
            for g in range(m.ngeom):
                b = int(m.geom_bodyid[g])
                if self.has_object and b == self.obj_body:
                    cls[g] = SEGMENTATION_CLASSES["object"]
                elif m.body_rootid[b] == robot_root:
                    cls[g] = SEGMENTATION_CLASSES["robot"]
                elif (m.geom(g).name or "").startswith("table"):
                    cls[g] = SEGMENTATION_CLASSES["table"]
            self._geom_class = cls
        return self._geom_class

    def close_renderer(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        for r in self._sensor_renderers.values():
            r.close()
        self._sensor_renderers.clear()

    def __del__(self):
        try:
            self.close_renderer()
        except Exception:
            pass


def _as_slice(idx: np.ndarray) -> slice | np.ndarray:
    """``idx`` as the equivalent slice where it is a run of consecutive addresses, else itself."""
    if len(idx) and np.array_equal(idx, np.arange(idx[0], idx[0] + len(idx))):
        return slice(int(idx[0]), int(idx[0]) + len(idx))
    return idx


def _pose(xmat: np.ndarray, xpos: np.ndarray) -> np.ndarray:
    """A 4×4 pose from MuJoCo's row-major 9-vector and position (read several times every step)."""
    T = np.empty((4, 4))
    T[:3, :3] = xmat.reshape(3, 3)
    T[:3, 3] = xpos
    T[3] = _LAST_ROW
    return T


_LAST_ROW = np.array([0.0, 0.0, 0.0, 1.0])
