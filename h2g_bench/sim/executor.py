"""Run a :class:`GripperPlan` through ``H2G-Place-v0`` and score it.

Phases, all at the env's control rate (20 Hz): approach from the home pose to a pre-grasp pose
offset 10 cm back along the approach axis, descend along it, close, follow the plan (resampled to
the control rate; the gripper opens where the plan's closing schedule ends), open, retreat 8 cm back
along the approach axis, settle. The trajectory record has the executed TCP poses, the gripper state
and the object poses at every control step.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from h2g_bench.geometry import FLIP_Z, interpolate_pose, make_pose, min_jerk, pose_to_pos_quat, resample_poses
from h2g_bench.plan import GripperPlan
from h2g_bench.sim.kinematics import arm_kinematics
from h2g_bench.sim.robot import ARMS
from h2g_bench.sim.scene_constants import CONTROL_DT

PREGRASP_OFFSET = 0.10
RETREAT_OFFSET = 0.08
APPROACH_S = 1.6
DESCEND_S = 0.8
CLOSE_S = 0.5
OPEN_S = 0.4
RETREAT_S = 0.6
SETTLE_S = 1.0
IK_FAILURE_SHARE = 0.25  # more plan steps than this with failed IK → status "ik_failure"


@dataclass
class ExecutionResult:
    status: str
    arm: str
    metrics: dict[str, Any]
    trajectory: dict[str, np.ndarray]
    timings: dict[str, float] = field(default_factory=dict)
    error: str = ""


def _offset(T: np.ndarray, dz: float) -> np.ndarray:
    return T @ make_pose(None, [0.0, 0.0, dz])


def _min_jerk(n: int) -> np.ndarray:
    """The n control-step progress values of a minimum-jerk move (its start excluded)."""
    return min_jerk(np.linspace(0, 1, n + 1)[1:])


def resample_plan(plan: GripperPlan, dt: float = CONTROL_DT) -> tuple[np.ndarray, np.ndarray]:
    """Plan poses and closing flags at the control rate (linear position + SLERP rotation)."""
    t = plan.timestamps - plan.timestamps[0]
    grid = np.arange(0.0, t[-1] + 1e-9, dt)
    if len(grid) == 0 or grid[-1] < t[-1] - 1e-9:
        grid = np.append(grid, t[-1])
    idx = np.clip(np.searchsorted(t, grid, side="right") - 1, 0, len(t) - 1)  # the flag in force at each step
    return resample_poses(t, plan.poses, grid), plan.closed[idx]


def flipped(plan: GripperPlan) -> GripperPlan:
    """The same grasp turned 180° about the approach axis (identical for a parallel-jaw gripper)."""
    P = plan.poses.copy()
    P[:, :3, :3] = P[:, :3, :3] @ FLIP_Z
    g = np.asarray(plan.grasp_pose).copy()
    g[:3, :3] = g[:3, :3] @ FLIP_Z
    return GripperPlan(poses=P, timestamps=plan.timestamps, closed=plan.closed, arm=plan.arm, grasp_pose=g,
                       width=plan.width, info=dict(plan.info, flipped=True))


class _WouldDraw(Exception):
    """A solve asked :class:`_NoDraws` for a random restart."""


class _NoDraws:
    """An ``rng`` that refuses every draw: IK that never restarts (every check converging on its first
    attempt) gives the same answer whatever generator it was handed, so a candidate checked with this
    one is checked as it would be after any other candidate's draws."""

    def uniform(self, *args, **kwargs):
        raise _WouldDraw


def _follow(kin, checks: list[np.ndarray], rng, stall_iters: int, flip: bool,
            beat: tuple | None = None, ties_win: bool = False) -> tuple[int, float, bool]:
    """(failed checks, summed error, whether it was cut) of one arm following ``checks``, each solve warm
    started from the last. ``beat``: stop once the key so far, (fails, flip, error), which only grows,
    can no longer come out below it (or equal to it, for a candidate that wins ties: ``ties_win``)."""
    q = None
    fails, err = 0, 0.0
    for T in checks:
        r = kin.ik(T, q, restarts=4 if q is None else 1, rng=rng, stall_iters=stall_iters)
        fails += int(not r.success)
        err += r.pos_err + 0.1 * r.rot_err
        q = r.q
        if beat is not None and ((fails, flip, err) > beat if ties_win else (fails, flip, err) >= beat):
            return fails, err, True
    return fails, err, False


def choose_arm(plan: GripperPlan, n_checks: int = 12, rng: np.random.Generator | None = None,
               arms: tuple[str, ...] = ARMS, stall_iters: int = 0, exhaustive: bool = True) -> tuple[str, bool, dict]:
    """The arm and grasp symmetry (as planned, or turned 180° about the approach) that IK follows best.

    Fewest failed checkpoints first, then the plan as given over its flip, then the smallest summed
    error (on a tie, the arm listed first); the symmetric variant matters because the wrist roll limits
    (±165°) can make one of the two much easier to follow. ``stall_iters`` ends each check's solve once
    it stalls (:meth:`ArmKinematics.ik`); the executor's own choice runs every solve out (0).

    ``exhaustive=False`` gives the same arm and symmetry from fewer solves, skipping only solves that
    cannot change it. The arms draw their random restarts from one ``rng`` in turn, so a candidate may be
    cut short only where no later solve would see the draws it skipped: (1) the last arm of the plan as
    given checked first with an rng that refuses draws — if every check converges without a restart,
    its result is the one it would have had after the first arm, and the first arm then stops once it
    cannot beat it; (2) otherwise the last candidate checked stops once it cannot beat the best. The
    report then holds a cut candidate's counts so far, marked ``"cut"``. :func:`execute` takes it (rows
    keep the outcome, not the report): on `mini`'s training episodes the arm out of reach, failing check
    after check, was most of the choice's CPU.
    """
    rng = rng or np.random.default_rng(0)
    idx = np.unique(np.linspace(0, len(plan.poses) - 1, n_checks).astype(int))
    report: dict[tuple[str, bool], tuple[int, float]] = {}
    cut: set[tuple[str, bool]] = set()
    for flip in (False, True):
        if flip and min(report.values())[0] == 0:
            break  # the plan as given is followed without failure: its flip can only tie and lose
        p = flipped(plan) if flip else plan
        checks = [_offset(p.grasp_pose, -PREGRASP_OFFSET), p.grasp_pose, *p.poses[idx]]
        if not exhaustive and not flip and len(arms) == 2:
            try:  # (1): the second arm first, if it needs no draw
                second = _follow(arm_kinematics(arms[1]), checks, _NoDraws(), stall_iters, flip)
            except _WouldDraw:
                second = None
            if second is not None:  # no restart, so every check converged: (0, error)
                f, e, was_cut = _follow(arm_kinematics(arms[0]), checks, rng, stall_iters, flip,
                                        beat=(second[0], flip, second[1]), ties_win=True)
                report[(arms[0], flip)] = (f, e)
                report[(arms[1], flip)] = second[:2]
                if was_cut:
                    cut.add((arms[0], flip))
                continue
        for i, arm in enumerate(arms):
            # (2): the flip's last arm, or the plan's last arm once another followed it unfailed
            last = not exhaustive and i == len(arms) - 1 and (flip or (bool(report) and min(report.values())[0] == 0))
            best = min((f, fl, e) for (_, fl), (f, e) in report.items()) if last else None
            f, e, was_cut = _follow(arm_kinematics(arm), checks, rng, stall_iters, flip, beat=best)
            report[(arm, flip)] = (f, e)
            if was_cut:
                cut.add((arm, flip))
    # the plan as given wins unless the flipped grasp has strictly fewer failed checkpoints
    arm, flip = min(report, key=lambda k: (report[k][0], k[1], report[k][1]))
    return arm, flip, {f"{a}{'_flipped' if f else ''}": {"ik_failed_checks": v[0], "ik_error_sum": round(v[1], 5),
                                                         **({"cut": True} if (a, f) in cut else {})}
                       for (a, f), v in report.items()}


def _pose_action(T: np.ndarray, grip: float) -> np.ndarray:
    return np.concatenate([pose_to_pos_quat(T), [grip]])


def plan_waypoints(plan: GripperPlan, home: np.ndarray) -> Iterator[tuple[np.ndarray, float, bool]]:
    """Every control step's (TCP target, gripper opening, in the plan phase) for ``plan`` from the TCP
    pose ``home``: approach the pre-grasp, descend, close, follow the plan, open, retreat, settle. The
    one definition of the phases, used by :func:`execute` and by closed-loop trackers."""
    def move(T_from: np.ndarray, T_to: np.ndarray, seconds: float, grip: float):
        for s in _min_jerk(max(1, int(round(seconds / CONTROL_DT)))):
            yield interpolate_pose(T_from, T_to, s), grip, False

    pre = _offset(plan.grasp_pose, -PREGRASP_OFFSET)
    yield from move(home, pre, APPROACH_S, 1.0)
    yield from move(pre, plan.grasp_pose, DESCEND_S, 1.0)
    for _ in range(int(round(CLOSE_S / CONTROL_DT))):
        yield plan.grasp_pose, 0.0, False
    poses, closed = resample_plan(plan)
    last = plan.grasp_pose
    for T, c in zip(poses, closed):
        yield T, 0.0 if c else 1.0, True
        last = T
    for _ in range(int(round(OPEN_S / CONTROL_DT))):
        yield last, 1.0, False
    yield from move(last, _offset(last, -RETREAT_OFFSET), RETREAT_S, 1.0)
    hold = _offset(last, -RETREAT_OFFSET)
    for _ in range(int(round(SETTLE_S / CONTROL_DT))):
        yield hold, 1.0, False


def execute(env, plan: GripperPlan, episode, *, seed: int = 0, mesh=None, full_arm_report: bool = False) -> ExecutionResult:
    """Execute ``plan`` for ``episode`` (an id or an Episode) on an ``ee_pose`` env; never raises on physics.

    The arm choice skips the solves that cannot change it (:func:`choose_arm`'s ``exhaustive=False``: the
    same arm and grasp, so the same episode; no row stores ``metrics["arm_choice"]``), unless
    ``full_arm_report``, where every candidate's counts are wanted in ``metrics["arm_choice"]``.
    """
    plan = plan.validate()
    base = env.unwrapped
    if base.control_mode != "ee_pose":
        raise ValueError("execute() needs an env with control_mode='ee_pose'")
    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    arm, flip, arm_report = choose_arm(plan, rng=rng, arms=ARMS if plan.arm == "auto" else (plan.arm,),
                                       exhaustive=full_arm_report)
    t_arm = time.perf_counter()
    if flip:
        plan = flipped(plan)
    options = {"episode": episode, "arm": arm}
    if mesh is not None:
        options["mesh"] = mesh
    _, info = env.reset(seed=seed, options=options)
    t_reset = time.perf_counter()

    ik_fail_plan = 0
    steps_plan = 0
    for T, grip, in_plan in plan_waypoints(plan, base.sim.tcp_pose(arm)):
        _, _, terminated, truncated, inf = env.step(_pose_action(T, grip))
        if in_plan:
            steps_plan += 1
            ik_fail_plan += int(inf.get("ik_failure", False))
        if terminated or truncated:
            break
    else:
        terminated = False
    t_sim = time.perf_counter()
    metrics = base.episode_metrics(planned_grasp_pose=plan.grasp_pose)
    t_score = time.perf_counter()
    metrics["ik_failures_plan"] = ik_fail_plan
    metrics["object_dropped"] = bool(terminated)
    status = "ok"
    if steps_plan and ik_fail_plan > IK_FAILURE_SHARE * steps_plan:
        status = "ik_failure"
    if arm_report:
        metrics["arm_choice"] = arm_report
    return ExecutionResult(
        status=status,
        arm=arm,
        metrics=metrics,
        trajectory=base.trajectory(),
        # the arm choice (IK over the plan's checkpoints for each arm and grasp symmetry) apart from the
        # env's reset, so a benchmark sees which of the two an episode's set-up time is
        timings={"arm_s": t_arm - t0, "reset_s": t_reset - t_arm, "sim_s": t_sim - t_reset, "score_s": t_score - t_sim},
        error="" if status == "ok" else f"IK failed on {ik_fail_plan}/{steps_plan} plan steps",
    )
