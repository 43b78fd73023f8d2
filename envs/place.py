"""``H2G-Place-v0``: reproduce a demonstrated pick-and-place with the R1 Lite.

Each reset rebuilds the scene for one episode of a dataset (object mesh, its initial pose and the
target placement) and hands the method-visible demonstration to the caller in ``info["demo"]``.

Actions
  ``control_mode="ee_pose"`` (default): ``[x, y, z, qw, qx, qy, qz, g]`` — an absolute TCP target
  pose for the active arm (IK inside, warm-started) and the gripper opening g ∈ [0, 1]
  (0 = close with the force limit, 1 = fully open).
  ``control_mode="joint_pos"``: ``[left q1..q6, left g, right q1..q6, right g]`` (GalaxeaManipSim's
  14-D layout).
  Normalised controllers for learned policies, every component in [-1, 1] (so ``RescaleAction`` and
  sampling are meaningful; no raw quaternion):
  ``control_mode="ee_delta_pose"``: ``[dx, dy, dz, rx, ry, rz, g]`` — the active arm's TCP target moves
  by ``EE_DELTA_POS``·(dx, dy, dz) m in the world frame and turns by the axis-angle
  ``EE_DELTA_ROT``·(rx, ry, rz) rad (world frame, about the TCP); g ↦ opening (g + 1) / 2.
  ``control_mode="joint_delta"``: ``[left dq1..dq6, left g, right dq1..dq6, right g]`` — each joint
  target moves by ``JOINT_DELTA``·dq rad (within the limits); g ↦ opening (g + 1) / 2.
  Deltas apply to the previous target (reset: the home pose), not to the measured state, so a held
  action of zeros holds the target and tracking error does not accumulate.
Termination: the object leaves the table, or (``terminate_on_success=True``) the task succeeds.
Truncation: ``max_episode_steps`` control steps (made with ``gym.make``, the registration's
``max_episode_steps`` = 600 through Gymnasium's ``TimeLimit``, so ``gym.make(..., max_episode_steps=N)``
works as everywhere else).

Every step's ``info`` carries the task's evaluation (cheap, like ManiSkill's ``evaluate()``):
``success`` (the released object rests within the success radius 0.1·W of its target),
``is_grasped`` (both fingers touch the object while the gripper closes), ``position_error_m`` and
``orientation_error_deg`` (to the target), and ``metrics``: the paper's SR, TOPA, TS and executed GOA
of what was executed so far. ``metrics`` is a lazy mapping (FastDTW costs ~5 ms): computed when read,
or when it is pickled (an async vector env), so a truncation by a ``TimeLimit`` reports it too; at the
env's own end of episode it is a plain dict.

Reward (``reward_mode``):
  ``sparse`` (default): 1 while ``success``, else 0.
  ``dense``: 5 on ``success``; otherwise reach + grasp + place + orient ∈ [0, 4], where
  reach = 1 − tanh(5·‖TCP − object‖), grasp = ``is_grasped``, and, once the object has been grasped,
  place = 1 − tanh(5·position error) and orient = 1 − orientation error / 180°.
  ``normalized_dense``: dense / 5 ∈ [0, 1].
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from h2g_bench import metrics
from h2g_bench.data.io import Dataset
from h2g_bench.data.schema import Episode
from h2g_bench.envs import MAX_EPISODE_STEPS
from h2g_bench.geometry import axis_angle_to_matrix, quat_to_matrix
from h2g_bench.scoring import score_episode
from h2g_bench.sim.assets import mesh_hash
from h2g_bench.sim.cameras import unproject
from h2g_bench.sim.kinematics import arm_kinematics
from h2g_bench.sim.robot import ARMS
from h2g_bench.sim.scene_constants import (
    CONTROL_DT,
    EE_DELTA_POS,
    EE_DELTA_ROT,
    JOINT_DELTA,
    TABLE_CENTER,
    TABLE_SIZE,
    TABLE_TOP_Z,
)
from h2g_bench.sim.simulation import SEGMENTATION_CLASSES, Simulation

STEP_IK_ITERS = 60  # the warm-started solve of each ee_pose step
CONTROL_MODES = ("ee_pose", "joint_pos", "ee_delta_pose", "joint_delta")
OBS_MODES = ("state", "rgbd", "pointcloud")
# the paper's four Table-8 viewpoints and a camera on each G1 wrist
SENSOR_CAMERAS = ("first_person", "ego_topdown", "third_person", "exo_topdown", "left_wrist", "right_wrist")
CLOSED_BELOW = 0.5  # gripper command below this counts as "holding" for the manipulation phase
SCENE_CACHE = 4  # compiled scenes an env keeps by default (episodes of one object recur out of order)
# An ee_pose step whose warm-started IK fails retries from random restarts (3 more solves). Those
# retries are what an unreachable plan costs (~20 ms a step, 600 steps an episode), so an episode may
# spend at most ik_retry_budget of them; later failing steps keep the warm-started best effort, and
# the episode is still scored as executed. 24: no committed row of cosmoh2g or the oracle on revision 3
# failed that often, so the budget bounds a hopeless plan without touching a feasible one (issue 21,
# item 3). None: unbounded, how the revision-3 rows were computed.
IK_RETRY_BUDGET: int | None = 24
REWARD_MODES = ("sparse", "dense", "normalized_dense")
_OBS_KEYS = {a: (f"{a}_qpos", f"{a}_qvel", f"{a}_tcp_pose", f"{a}_gripper_width") for a in ARMS}
DENSE_MAX = 5.0


class LazyMetrics(Mapping):
    """The paper's metrics of an episode as it stood at one step, computed on first read (FastDTW is
    the cost). Pickles as the computed dict, so it crosses process boundaries as plain data."""

    def __init__(self, compute: Callable[[], dict[str, Any]]):
        self._compute: Callable[[], dict[str, Any]] | None = compute
        self._value: dict[str, Any] | None = None

    def _get(self) -> dict[str, Any]:
        if self._value is None:
            assert self._compute is not None
            self._value, self._compute = self._compute(), None
        return self._value

    def __getitem__(self, key: str) -> Any:
        return self._get()[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._get())

    def __len__(self) -> int:
        return len(self._get())

    def __reduce__(self):
        return dict, (dict(self._get()),)

    def __eq__(self, other: object) -> bool:
        """Equal metrics, NaN included (GOA and TS are NaN before a grasp): two identical rollouts
        compare equal, as Gymnasium's determinism check expects."""
        if not isinstance(other, Mapping) or set(self) != set(other):
            return False
        return all(a == b or (isinstance(a, float) and isinstance(b, float) and np.isnan(a) and np.isnan(b))
                   for a, b in ((self[k], other[k]) for k in self))

    __hash__ = None  # mutable-looking mapping: like dict, not hashable

    def __repr__(self) -> str:
        return "LazyMetrics(not computed yet)" if self._value is None else f"LazyMetrics({self._value!r})"


class PlaceEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": int(round(1 / CONTROL_DT))}

    def __init__(self, dataset: str | Path | Dataset | None = None, split: str = "test",
                 control_mode: str = "ee_pose", arm: str = "auto", render_mode: str | None = None,
                 camera: str = "third_person", max_episode_steps: int | None = MAX_EPISODE_STEPS,
                 episodes: list[str] | None = None, scene_cache: int = SCENE_CACHE,
                 ik_retry_budget: int | None = IK_RETRY_BUDGET, reward_mode: str = "sparse",
                 terminate_on_success: bool = False, obs_mode: str = "state",
                 sensor_cameras: tuple[str, ...] = SENSOR_CAMERAS, sensor_size: tuple[int, int] = (128, 128),
                 privileged_target: bool = False):
        if control_mode not in CONTROL_MODES:
            raise ValueError(f"control_mode must be one of {CONTROL_MODES}, got {control_mode!r}")
        if arm not in (*ARMS, "auto"):
            raise ValueError(f"arm must be 'left', 'right' or 'auto', got {arm!r}")
        if reward_mode not in REWARD_MODES:
            raise ValueError(f"reward_mode must be one of {REWARD_MODES}, got {reward_mode!r}")
        self.reward_mode = reward_mode
        if obs_mode not in OBS_MODES:
            raise ValueError(f"obs_mode must be one of {OBS_MODES}, got {obs_mode!r}")
        unknown = [c for c in sensor_cameras if c not in SENSOR_CAMERAS]
        if unknown or not sensor_cameras:
            raise ValueError(f"sensor_cameras must be a non-empty subset of {SENSOR_CAMERAS}, got {sensor_cameras!r}")
        if len(sensor_size) != 2 or min(sensor_size) < 8:
            raise ValueError(f"sensor_size must be (width, height) of at least 8 pixels, got {sensor_size!r}")
        self.obs_mode, self.sensor_cameras = obs_mode, tuple(sensor_cameras)
        self.sensor_size = (int(sensor_size[0]), int(sensor_size[1]))
        # The target pose is the answer the demonstration has to convey; a policy sees it only when asked
        # for (goal-conditioned RL), and then it is privileged information, as is the ghost in images.
        self.privileged_target = bool(privileged_target)
        self.terminate_on_success = bool(terminate_on_success)
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode must be None, 'rgb_array' or 'human', got {render_mode!r}")
        if render_mode == "human":
            _require_display()
        self._viewer: Any = None
        self._viewer_model: Any = None
        self.control_mode = control_mode
        self.arm_option = arm
        self.render_mode = render_mode
        self.camera = camera
        # None: no limit of the env's own (gym.make leaves the limit to Gymnasium's TimeLimit)
        self.max_episode_steps = None if max_episode_steps is None else int(max_episode_steps)
        self._dataset_arg = dataset
        self.split = split
        self._episode_ids = episodes
        self._dataset: Dataset | None = dataset if isinstance(dataset, Dataset) else None
        self.sim: Simulation | None = None
        self._scenes: dict[str, Simulation] = {}  # compiled scenes by object mesh, least recently used first
        self.scene_cache = int(scene_cache)  # how many to keep; 0 compiles every reset afresh
        if ik_retry_budget is not None and int(ik_retry_budget) < 0:
            raise ValueError(f"ik_retry_budget must be None or >= 0, got {ik_retry_budget!r}")
        self.ik_retry_budget = None if ik_retry_budget is None else int(ik_retry_budget)
        # the episode being scored; private because its target and truth are the answer (methods get
        # info["demo"], a read-only copy without gripper or truth fields)
        self._episode: Episode | None = None
        self.arm = "left"
        self.action_space = self._action_space()
        self.observation_space = self._observation_space()
        self._reset_record()

    def _action_space(self) -> spaces.Box:
        if self.control_mode == "ee_pose":
            low = np.array([-2, -2, 0, -1, -1, -1, -1, 0], dtype=np.float64)
            high = np.array([2, 2, 2.5, 1, 1, 1, 1, 1], dtype=np.float64)
        elif self.control_mode in ("ee_delta_pose", "joint_delta"):
            n = 7 if self.control_mode == "ee_delta_pose" else 14
            low, high = -np.ones(n), np.ones(n)
        else:
            kin = [arm_kinematics(a) for a in ARMS]
            low = np.concatenate([np.r_[k.lower, 0.0] for k in kin])
            high = np.concatenate([np.r_[k.upper, 1.0] for k in kin])
        return spaces.Box(low, high, dtype=np.float64)

    def _observation_space(self) -> spaces.Dict:
        big = np.inf
        obs: dict[str, spaces.Space] = {}
        for a in ARMS:
            obs[f"{a}_qpos"] = spaces.Box(-big, big, (6,), np.float64)
            obs[f"{a}_qvel"] = spaces.Box(-big, big, (6,), np.float64)
            obs[f"{a}_tcp_pose"] = spaces.Box(-big, big, (7,), np.float64)
            obs[f"{a}_gripper_width"] = spaces.Box(-0.01, 0.11, (1,), np.float64)
        obs["object_pose"] = spaces.Box(-big, big, (7,), np.float64)
        if self.privileged_target:
            obs["target_pose"] = spaces.Box(-big, big, (7,), np.float64)
        obs.update(self._sensor_spaces())
        return spaces.Dict(obs)

    def _sensor_spaces(self) -> dict[str, spaces.Space]:
        """The camera part of the observation space for obs_mode rgbd / pointcloud (ManiSkill's layout:
        sensor_data per camera, sensor_param with each camera's K and pose, or one fused point cloud)."""
        if self.obs_mode == "state":
            return {}
        w, h = self.sensor_size
        params = spaces.Dict({c: spaces.Dict({"K": spaces.Box(0, np.inf, (3, 3), np.float64),
                                              "T_world_cam": spaces.Box(-np.inf, np.inf, (4, 4), np.float64)})
                              for c in self.sensor_cameras})
        if self.obs_mode == "rgbd":
            data = spaces.Dict({c: spaces.Dict({"rgb": spaces.Box(0, 255, (h, w, 3), np.uint8),
                                                "depth": spaces.Box(0, np.inf, (h, w, 1), np.float32)})
                                for c in self.sensor_cameras})
            return {"sensor_data": data, "sensor_param": params}
        n = len(self.sensor_cameras) * w * h
        cloud = spaces.Dict({"xyzw": spaces.Box(-np.inf, np.inf, (n, 4), np.float32),
                             "rgb": spaces.Box(0, 255, (n, 3), np.uint8),
                             "segmentation": spaces.Box(0, max(SEGMENTATION_CLASSES.values()), (n, 1), np.int16)})
        return {"pointcloud": cloud, "sensor_param": params}

    # ------------------------------------------------------------------------------ data
    @property
    def dataset(self) -> Dataset:
        """The dataset episodes come from. A suite name is resolved to its dataset above the env
        (``gym.make`` goes through :func:`h2g_bench.make_env.make_place_env`), so the env itself knows
        only the dataset format, not how datasets are built."""
        if self._dataset is None:
            if self._dataset_arg is None:
                raise ValueError("PlaceEnv needs a dataset: PlaceEnv(dataset=DIR), or "
                                 "gym.make('H2G-Place-v0', suite='mini') to use a suite's dataset")
            self._dataset = Dataset(self._dataset_arg)
        return self._dataset

    def _pick_episode(self, options: dict[str, Any]) -> tuple[Episode, Any]:
        ep = options.get("episode")
        mesh = options.get("mesh")
        if isinstance(ep, Episode):
            if mesh is None:
                mesh = self.dataset.mesh(ep.object_id)
            return ep, mesh
        if ep is None:
            ids = self._episode_ids or self.dataset.episode_ids(self.split, include_flagged=False)
            if not ids:
                raise ValueError(f"split '{self.split}' of {self.dataset.root} has no episodes")
            ep = ids[int(self.np_random.integers(len(ids)))]
        episode = self.dataset.load(str(ep))
        return episode, mesh if mesh is not None else self.dataset.mesh(episode.object_id)

    # ------------------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        episode, mesh = self._pick_episode(options)
        arm = self._choose_arm(episode, options.get("arm", self.arm_option))
        self._load_scene(episode, mesh)
        self._initialize_episode(episode, arm)
        return self._obs(), {"demo": episode.to_demo(mesh), "episode_id": episode.id, "arm": self.arm}

    def step(self, action):
        if self.sim is None:
            raise RuntimeError("call reset() before step()")
        a = self._check_action(action)
        info: dict[str, Any] = {"ik_failure": False}
        grip = self._apply_action(a, info)
        self.sim.step()
        self._now = {}
        self._steps += 1
        self._record(grip.get(self.arm, 1.0))
        obs = self._obs()
        evaluation = self.evaluate(grip.get(self.arm, 1.0))
        info.update(evaluation)
        terminated, truncated = self._done(evaluation)
        reward = self._reward(evaluation)
        info["metrics"] = self.episode_metrics() if terminated or truncated else self._lazy_metrics()
        return obs, reward, terminated, truncated, info

    # ------------------------------------------------------------------------------ hooks
    # One job each, in the order reset and step call them (ManiSkill's _load_scene /
    # _initialize_episode / evaluate / _get_obs): a variant of the task overrides one, not the loop.
    def _choose_arm(self, episode: Episode, arm: str) -> str:
        """The arm that executes: as asked, or for "auto" the one on the object's side of the table."""
        if arm == "auto":
            arm = "left" if episode.start_pose[1, 3] >= 0 else "right"
        if arm not in ARMS:
            raise ValueError(f"options['arm'] must be 'left', 'right' or 'auto', got {arm!r}")
        return arm

    def _load_scene(self, episode: Episode, mesh: Any) -> None:
        """The episode's scene (robot, table, the object at its start, the target marker): compiled once
        per object and env, then moved to each episode's poses (:meth:`Simulation.set_episode_poses`)."""
        if self.sim is not None:
            self.sim.close_renderer()
        # forget the previous episode first: an interrupted reset must not leave its scene looking current
        self.sim, self._episode = None, None
        self._reset_record()
        start, end = episode.start_pose, episode.target_pose
        key = mesh_hash(mesh)
        sim = self._scenes.pop(key, None)
        if sim is None:
            sim = Simulation(mesh, start, end)
        else:
            sim.set_episode_poses(start, end)
        self._scenes[key] = sim  # most recently used last
        while self._scenes and len(self._scenes) > self.scene_cache:
            self._scenes.pop(next(iter(self._scenes)))
        self.sim, self._episode = sim, episode

    def _initialize_episode(self, episode: Episode, arm: str) -> None:
        """The robot at home, IK warm starts from it, and the object settled onto the table."""
        self.arm = arm
        self._q_warm = {a: self.sim.arm_qpos(a) for a in ARMS}
        self._ik_last: dict[str, tuple[bytes, Any]] = {}  # each arm's last (target bytes, IK result)
        self._tcp_target = self.sim.tcp_pose(arm)  # what ee_delta_pose moves
        self._q_target = {a: self.sim.arm_target(a).copy() for a in ARMS}  # what joint_delta moves
        self.sim.step(50)
        self._now = {}

    def _check_action(self, action: Any) -> np.ndarray:
        return check_action(action, self.action_space, self.control_mode)

    def _apply_action(self, a: np.ndarray, info: dict[str, Any]) -> dict[str, float]:
        """Set the arm and gripper targets from an action; returns the gripper command per arm."""
        if self.control_mode in ("ee_pose", "ee_delta_pose"):
            if self.control_mode == "ee_pose":
                q = a[3:7]
                T = np.eye(4)
                T[:3, :3] = quat_to_matrix(q)
                T[:3, 3] = a[:3]
                g = float(a[7])
            else:
                T = self._tcp_target.copy()
                T[:3, 3] += EE_DELTA_POS * a[:3]
                T[:3, :3] = axis_angle_to_matrix(EE_DELTA_ROT * a[3:6]) @ T[:3, :3]
                self._tcp_target = T
                g = 0.5 * (float(a[6]) + 1.0)
            key, last = T.tobytes(), self._ik_last.get(self.arm)
            if (last is not None and last[0] == key and last[1].success and last[1].iterations < STEP_IK_ITERS
                    and last[1].q is self._q_warm[self.arm]):
                # The arm holds a pose (closing, opening, settling). The last solve converged at a check, so
                # the same solve from its answer would stop at its first check with that answer (the same
                # q, pos_err and rot_err): it is reused rather than recomputed.
                res = last[1]
            else:
                res = arm_kinematics(self.arm).ik(T, self._q_warm[self.arm], restarts=0, max_iters=STEP_IK_ITERS)
            self._ik_last[self.arm] = (key, res)
            if not res.success and (self.ik_retry_budget is None or self._ik_retries < self.ik_retry_budget):
                self._ik_retries += 1
                # a fresh start can escape a local minimum; keep whichever is better
                retry = arm_kinematics(self.arm).ik(T, self._q_warm[self.arm], restarts=3, max_iters=80,
                                                    rng=self.np_random)
                if retry.pos_err + 0.1 * retry.rot_err < res.pos_err + 0.1 * res.rot_err:
                    res = retry
            info["ik_failure"] = not res.success
            info["ik_pos_err"] = res.pos_err
            self._ik_failures += int(not res.success)
            self._q_warm[self.arm] = res.q
            self.sim.set_arm_target(self.arm, res.q)
            grip = {self.arm: g}
        elif self.control_mode == "joint_pos":
            grip = {}
            for i, arm in enumerate(ARMS):
                self.sim.set_arm_target(arm, a[7 * i : 7 * i + 6])
                grip[arm] = float(a[7 * i + 6])
        else:  # joint_delta
            grip = {}
            for i, arm in enumerate(ARMS):
                kin = arm_kinematics(arm)
                self._q_target[arm] = np.clip(self._q_target[arm] + JOINT_DELTA * a[7 * i : 7 * i + 6],
                                              kin.lower, kin.upper)
                self.sim.set_arm_target(arm, self._q_target[arm])
                grip[arm] = 0.5 * (float(a[7 * i + 6]) + 1.0)
        for arm, g in grip.items():
            self.sim.set_gripper(arm, g)
        return grip

    def evaluate(self, grip_cmd: float) -> dict[str, Any]:
        """The task's state after a step: success (released at the target), grasp, errors to the target."""
        obj, target = self._pose_now("object"), self._episode.target_pose
        grasped = grip_cmd < CLOSED_BELOW and self.sim.object_in_contact_with_fingers(self.arm) >= 2
        self._was_grasped |= grasped
        d = obj[:3, 3] - target[:3, 3]
        pos_err = math.sqrt(d.dot(d))  # np.linalg.norm's own arithmetic for a vector, without its overhead
        return {
            "success": metrics.success_at(pos_err) and grip_cmd >= CLOSED_BELOW,
            "is_grasped": bool(grasped),
            "position_error_m": pos_err,
            "orientation_error_deg": _angle_deg(obj[:3, :3], target[:3, :3]),
            "object_off_table": self._object_off_table(),
        }

    def _done(self, ev: dict[str, Any]) -> tuple[bool, bool]:
        """(terminated: the object left the table, or success where asked; truncated: the env's own step limit)."""
        terminated = ev["object_off_table"] or (self.terminate_on_success and ev["success"])
        truncated = self.max_episode_steps is not None and self._steps >= self.max_episode_steps
        return bool(terminated), bool(truncated)

    def _reward(self, ev: dict[str, Any]) -> float:
        if self.reward_mode == "sparse":
            return float(ev["success"])
        if ev["success"]:
            dense = DENSE_MAX
        else:
            tcp = self._pose_now(self.arm)[:3, 3]
            dense = 1.0 - np.tanh(5.0 * np.linalg.norm(tcp - self._pose_now("object")[:3, 3])) + float(ev["is_grasped"])
            if self._was_grasped:
                dense += 1.0 - np.tanh(5.0 * ev["position_error_m"]) + 1.0 - ev["orientation_error_deg"] / 180.0
        return float(dense / DENSE_MAX if self.reward_mode == "normalized_dense" else dense)

    def _lazy_metrics(self) -> LazyMetrics:
        """The metrics at this step, computed only if someone reads them (the records are append-only
        within an episode, so the first k entries stay what they were)."""
        k, obj, grasp, episode = self._steps, self._pose_now("object"), self._grasp_pose, self._episode
        tcp, closed, ik_failures = self._tcp, self._closed, self._ik_failures

        def compute() -> dict[str, Any]:
            m = score_episode(episode, final_object_pose=obj, executed_tcp_positions=_manipulation_positions(
                tcp[:k], closed[:k]), executed_grasp_pose=grasp, planned_grasp_pose=None)
            m["ik_failures"], m["steps"] = ik_failures, k
            return m

        return LazyMetrics(compute)

    def render(self):
        if self.sim is None or self.render_mode is None:
            return None
        if self.render_mode == "human":
            return self._render_human()
        return self.sim.render(self.camera)

    def _render_human(self) -> None:
        """MuJoCo's own passive viewer on the current scene (relaunched when the object, and so the
        compiled model, changes)."""
        import mujoco.viewer

        if self._viewer is not None and (self._viewer_model is not self.sim.model or not self._viewer.is_running()):
            self._viewer.close()
            self._viewer = None
        if self._viewer is None:
            self._viewer = mujoco.viewer.launch_passive(self.sim.model, self.sim.data)
            self._viewer_model = self.sim.model
        self._viewer.sync()

    def close(self):
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None
        if self.sim is not None:
            self.sim.close_renderer()

    # ------------------------------------------------------------------------------ helpers
    def _obs(self) -> dict[str, np.ndarray]:
        s = self.sim
        out = {}
        for a, (qpos, qvel, tcp, width) in _OBS_KEYS.items():
            out[qpos] = s.arm_qpos(a)
            out[qvel] = s.arm_qvel(a)
            out[tcp] = _pos_quat_of(*s.tcp_frame(a))  # from the physics' arrays: no 4×4 for the other arm
            out[width] = np.array([min(max(s.gripper_width(a), -0.01), 0.11)])
        out["object_pose"] = _pos_quat_of(*s.object_frame())
        if self.privileged_target:
            out["target_pose"] = _pos_quat(self._episode.target_pose)
        if self.obs_mode != "state":
            out.update(self._sensor_obs())
        return out

    def _sensor_obs(self) -> dict[str, Any]:
        w, h = self.sensor_size
        frames = {c: self.sim.render_sensor(c, w, h, show_target=self.privileged_target,
                                            segmentation=self.obs_mode == "pointcloud") for c in self.sensor_cameras}
        params = {c: {"K": f["K"], "T_world_cam": f["T_world_cam"]} for c, f in frames.items()}
        if self.obs_mode == "rgbd":
            return {"sensor_data": {c: {"rgb": f["rgb"], "depth": f["depth"]} for c, f in frames.items()},
                    "sensor_param": params}
        xyzw, rgb, seg = [], [], []
        v, u = np.mgrid[0:h, 0:w]
        uv = np.stack([u, v], axis=-1).reshape(-1, 2) + 0.5  # pixel centres
        for f in frames.values():
            d = f["depth"].reshape(-1).astype(np.float64)
            valid = (d > 0) & (d < self.sim.model.vis.map.zfar * self.sim.model.stat.extent * 0.99)
            p = unproject(uv, d, f["K"], f["T_world_cam"])
            xyzw.append(np.concatenate([np.where(valid[:, None], p, 0.0), valid[:, None]], axis=1))
            rgb.append(f["rgb"].reshape(-1, 3))
            seg.append(f["segmentation"].reshape(-1, 1))
        return {"pointcloud": {"xyzw": np.concatenate(xyzw).astype(np.float32), "rgb": np.concatenate(rgb),
                               "segmentation": np.concatenate(seg)},
                "sensor_param": params}

    def _pose_now(self, which: str) -> np.ndarray:
        """The object's ("object") or an arm's TCP pose after the last physics step, read from the
        simulation once per step: the observation, evaluate, the reward, the record and the metrics all
        need them (five object reads a step before). Read-only, because they are shared."""
        T = self._now.get(which)
        if T is None:
            T = self.sim.object_pose() if which == "object" else self.sim.tcp_pose(which)
            T.flags.writeable = False
            self._now[which] = T
        return T

    def _reset_record(self) -> None:
        self._now: dict[str, np.ndarray] = {}  # this step's poses (see _pose_now)
        self._steps = 0
        self._ik_failures = 0
        self._ik_retries = 0
        self._was_grasped = False
        self._tcp: list[np.ndarray] = []
        self._closed: list[bool] = []
        self._grasp_pose: np.ndarray | None = None
        self._objects: list[np.ndarray] = []

    def _record(self, grip_cmd: float) -> None:
        T = self._pose_now(self.arm)
        closed = grip_cmd < CLOSED_BELOW
        if closed and self._grasp_pose is None:
            self._grasp_pose = T
        self._tcp.append(T)
        self._closed.append(closed)
        self._objects.append(self._pose_now("object"))

    def _object_off_table(self) -> bool:
        p = self._pose_now("object")[:3, 3]
        hx, hy = TABLE_SIZE[0] / 2 + 0.05, TABLE_SIZE[1] / 2 + 0.05
        off_xy = abs(p[0] - TABLE_CENTER[0]) > hx or abs(p[1] - TABLE_CENTER[1]) > hy
        return bool(p[2] < TABLE_TOP_Z - 0.05 or off_xy)

    def trajectory(self) -> dict[str, np.ndarray]:
        """What was executed so far, at control rate: TCP poses, closed flags, object poses."""
        return {
            "tcp_poses": np.array(self._tcp).reshape(-1, 4, 4),
            "closed": np.array(self._closed, dtype=bool),
            "object_poses": np.array(self._objects).reshape(-1, 4, 4),
        }

    def manipulation_tcp_positions(self) -> np.ndarray:
        """Executed TCP positions from the first close to the last release."""
        return _manipulation_positions(self._tcp, self._closed)

    @property
    def episode_id(self) -> str | None:
        """The id of the episode whose scene is loaded (None before the first reset completes)."""
        return None if self._episode is None else self._episode.id

    def episode_metrics(self, planned_grasp_pose: np.ndarray | None = None,
                        final_object_pose: np.ndarray | None = None) -> dict[str, Any]:
        """The paper's metrics of what was executed so far (``final_object_pose``: default the current one)."""
        m = score_episode(
            self._episode,
            final_object_pose=self._pose_now("object") if final_object_pose is None else final_object_pose,
            executed_tcp_positions=self.manipulation_tcp_positions(),
            executed_grasp_pose=self._grasp_pose,
            planned_grasp_pose=planned_grasp_pose,
        )
        m["ik_failures"] = self._ik_failures
        m["steps"] = self._steps
        return m


def check_action(action: Any, space: spaces.Box, control_mode: str) -> np.ndarray:
    """The action as float64, or a ValueError saying what is wrong with it (shape, NaN, a zero
    quaternion); the vector runner checks actions with it before sending them to a sub-env."""
    a = np.asarray(action, dtype=np.float64)
    if a.shape != space.shape:
        raise ValueError(f"action must have shape {space.shape}, got {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError("action contains NaN or inf")
    if control_mode == "ee_pose" and math.sqrt((q := a[3:7]).dot(q)) < 1e-6:
        raise ValueError("action quaternion has zero norm")
    return a


def _manipulation_positions(tcp: list[np.ndarray], closed: list[bool]) -> np.ndarray:
    """TCP positions from the first close to the last release of a record."""
    c = np.array(closed, dtype=bool)
    if not c.any():
        return np.zeros((0, 3))
    idx = np.flatnonzero(c)
    return np.array(tcp)[idx[0] : idx[-1] + 1, :3, 3]


def _require_display() -> None:
    """render_mode="human" opens a window: fail at construction, saying what to do, where there is none."""
    import os

    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise RuntimeError("render_mode='human' opens MuJoCo's viewer window, but this machine has no display "
                           "(DISPLAY and WAYLAND_DISPLAY are unset); use render_mode='rgb_array' (frames as "
                           "arrays, e.g. with gymnasium.wrappers.RecordVideo) or `h2g-bench render`")
    if os.environ.get("MUJOCO_GL") in ("egl", "osmesa", "disabled"):
        raise RuntimeError(f"render_mode='human' needs MuJoCo's windowed backend, but MUJOCO_GL="
                           f"{os.environ['MUJOCO_GL']} (headless) is set; unset it (or set MUJOCO_GL=glfw) "
                           "before importing h2g_bench")


def _pos_quat(T: np.ndarray) -> np.ndarray:
    """[x, y, z, qw, qx, qy, qz] with qw ≥ 0, by MuJoCo's C conversion: observations are built every step
    (the actions' path keeps geometry.pose_to_pos_quat, whose bits the committed rows depend on)."""
    return _pos_quat_of(T[:3, 3], T[:3, :3].astype(np.float64).ravel())


def _pos_quat_of(pos: np.ndarray, mat9: np.ndarray) -> np.ndarray:
    """:func:`_pos_quat` of a position and a row-major rotation 9-vector (MuJoCo's own layout)."""
    out = np.empty(7)
    out[:3] = pos
    mujoco.mju_mat2Quat(out[3:], mat9)
    if out[3] < 0:
        out[3:] *= -1.0
    return out


def _angle_deg(Ra: np.ndarray, Rb: np.ndarray) -> float:
    """The angle of Raᵀ·Rb in degrees, from its trace (per-step evaluation; the metrics use geometry's)."""
    c = (float(np.einsum("ij,ij->", Ra, Rb)) - 1.0) / 2.0
    return float(np.degrees(np.arccos(min(1.0, max(-1.0, c)))))
