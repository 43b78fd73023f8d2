"""Arm kinematics with Pinocchio, built from the very MJCF the simulator runs.

Pinocchio's MJCF parser reads only the first top-level body and, like MuJoCo, needs
``angle="radian"``; the robot-only model from :func:`h2g_bench.sim.robot.build_robot` satisfies
both. Each arm becomes a reduced 6-DoF model (torso locked at the init pose, the other arm and the
fingers locked), and the TCP is a fixed frame on ``<arm>_gripper_link``.

IK is damped least squares on the 6-D pose error (log map), with joint limits, warm start and
random restarts; it always returns its best attempt and says whether it converged.
"""

from __future__ import annotations

import functools
import math
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

try:  # the LAPACK gufunc behind np.linalg.solve, without the wrapper's per-call checks (~40 µs each)
    from numpy.linalg._umath_linalg import solve1 as _lapack_solve1
except ImportError:  # pragma: no cover - a NumPy that moved it: the public wrapper computes the same
    _lapack_solve1 = None

from h2g_bench.sim.robot import ARMS, T_GRIPPER_TCP, RobotNames, build_robot, home_qpos

POS_TOL = 2e-3  # m
ROT_TOL = np.radians(2.0)


def solve_damped(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.linalg.solve(A, b)`` for one well-conditioned float64 system, bit for bit.

    The IK's inner loop solves one 6×6 system per iteration, hundreds of thousands per run; the
    public wrapper spends ~40 µs per call on type promotion and an errstate context around the same
    LAPACK ``gesv`` gufunc called here. Its only other job, raising on a singular matrix, cannot
    arise: the callers add a positive damping to a Gram matrix.
    """
    if _lapack_solve1 is None:  # pragma: no cover
        return np.linalg.solve(A, b)
    return _lapack_solve1(A, b, signature="dd->d")


@dataclass
class IKResult:
    q: np.ndarray
    success: bool
    pos_err: float
    rot_err: float
    iterations: int


@functools.lru_cache(maxsize=1)
def _full_model() -> pin.Model:
    root = build_robot()
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "r1_lite.xml"
        path.write_text(root.to_xml_string())
        return pin.buildModelFromMJCF(str(path))


class ArmKinematics:
    """FK / Jacobian / IK for one arm's TCP in the world frame (robot base fixed at the origin)."""

    def __init__(self, arm: str):
        if arm not in ARMS:
            raise ValueError(f"arm must be one of {ARMS}, got {arm!r}")
        self.arm = arm
        self.names = RobotNames(arm)
        full = _full_model()
        home = home_qpos()
        q_ref = pin.neutral(full)
        lock = []
        for jid in range(1, full.njoints):
            name = full.names[jid]
            idx = full.joints[jid].idx_q
            if name in home:
                q_ref[idx] = home[name]
            if name not in self.names.joints:
                lock.append(jid)
        self.model = pin.buildReducedModel(full, lock, q_ref)
        self.data = self.model.createData()
        order = [self.model.names[j] for j in range(1, self.model.njoints)]
        if order != self.names.joints:
            raise RuntimeError(f"unexpected joint order in the reduced model: {order}")
        self.frame_id = self.model.getFrameId(self.names.gripper_body)
        self.lower = self.model.lowerPositionLimit.copy()
        self.upper = self.model.upperPositionLimit.copy()
        self.T_link_tcp = pin.SE3(T_GRIPPER_TCP[:3, :3].copy(), T_GRIPPER_TCP[:3, 3].copy())
        self._tcp_from_link = self.T_link_tcp.inverse().action  # maps the link's Jacobian to the TCP's
        self.q_home = np.array([home[n] for n in self.names.joints])
        # (q bytes, TCP pose) of the last converged solve: the env's next step starts from that very q,
        # so its first forward kinematics is this one (the same q, so the same bits) and is not redone
        self._last_fk: tuple[bytes, pin.SE3] | None = None

    # ------------------------------------------------------------------------------ FK
    def fk(self, q: np.ndarray) -> np.ndarray:
        """World TCP pose (4×4) at joint positions q (6,)."""
        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, float))
        return (self.data.oMf[self.frame_id] * self.T_link_tcp).homogeneous

    def _tcp_se3(self, q: np.ndarray) -> pin.SE3:
        # the one frame IK needs, not all 50 (the same products, so the same bits: half the time)
        pin.forwardKinematics(self.model, self.data, q)
        return pin.updateFramePlacement(self.model, self.data, self.frame_id) * self.T_link_tcp

    # ------------------------------------------------------------------------------ IK
    def ik(self, target: np.ndarray, q_init: np.ndarray | None = None, *, restarts: int = 8,
           max_iters: int = 150, rng: np.random.Generator | None = None, rot_weight: float = 1.0,
           stall_iters: int = 0) -> IKResult:
        """Damped least squares toward a TCP pose. Returns the best attempt; never raises on failure.

        ``stall_iters`` > 0 ends an attempt once its error (pos_err + 0.1·rot_err, the ranking of
        attempts) has fallen by less than STALL_GAIN over the last ``stall_iters`` iterations: on a target out
        of reach the solve otherwise runs to ``max_iters``. 0 (the default, every listed revision and
        the executor): run to convergence or ``max_iters``."""
        target = np.asarray(target, float)
        if target.shape != (4, 4) or not np.isfinite(target).all():
            raise ValueError(f"IK target must be a finite 4x4 pose, got shape {target.shape}")
        oMdes = pin.SE3(target[:3, :3], target[:3, 3])
        best: IKResult | None = None
        for attempt in range(restarts + 1):
            if attempt == 0:
                q0 = self.q_home if q_init is None else np.asarray(q_init, float)
            else:
                if rng is None:  # made only when a restart needs it: 20 µs of every warm-started step
                    rng = np.random.default_rng(0)
                q0 = rng.uniform(self.lower, self.upper)
            res = self._dls(oMdes, q0, max_iters, rot_weight, stall_iters)
            if best is None or (res.success and not best.success) or (
                res.success == best.success and res.pos_err + 0.1 * res.rot_err < best.pos_err + 0.1 * best.rot_err
            ):
                best = res
            if best.success:
                break
        assert best is not None
        return best

    def _dls(self, oMdes: pin.SE3, q0: np.ndarray, max_iters: int, rot_weight: float,
             stall_iters: int = 0) -> IKResult:
        """The solver's inner loop. Every IK in the suite runs here (generation, the executor, the plan
        optimisers), so it avoids numpy's per-call overheads where that keeps the arithmetic — and so
        every generated byte and committed row — the same: the identity weight is skipped rather than
        multiplied, constants are built once, norms are ``sqrt(v·v)`` as ``np.linalg.norm`` computes them,
        and the 6×6 solve calls LAPACK directly (:func:`solve_damped`)."""
        lower, upper = self.lower, self.upper
        q = np.minimum(np.maximum(q0, lower), upper)
        damped = _DAMPING
        W = None if rot_weight == 1.0 else np.diag([1, 1, 1, rot_weight, rot_weight, rot_weight]).astype(float)
        target = oMdes.translation
        pos_err = rot_err = np.inf
        history: list[float] = []  # the error at each iteration, kept only where stall_iters asks
        last = self._last_fk
        for it in range(max_iters):
            if it == 0 and last is not None and last[0] == q.tobytes():
                cur = last[1]
            else:
                cur = self._tcp_se3(q)
            # error in the local (TCP) frame, as pin's log6 convention expects
            dM = cur.actInv(oMdes)
            err = pin.log6(dM).vector
            dp = target - cur.translation
            pos_err = math.sqrt(dp.dot(dp))
            er = err[3:]
            rot_err = math.sqrt(er.dot(er))
            if pos_err < POS_TOL * 0.25 and rot_err < ROT_TOL * 0.25:
                self._last_fk = (q.tobytes(), cur)
                return IKResult(q, True, pos_err, rot_err, it)
            if stall_iters:
                history.append(pos_err + 0.1 * rot_err)
                if it >= stall_iters and history[-1] > STALL_GAIN * history[-1 - stall_iters]:
                    return IKResult(q, pos_err < POS_TOL and rot_err < ROT_TOL, pos_err, rot_err, it)
            J = pin.computeFrameJacobian(self.model, self.data, q, self.frame_id, pin.ReferenceFrame.LOCAL)
            # Jacobian of the TCP frame from that of the link frame
            Jw = pin.Jlog6(dM) @ (self._tcp_from_link @ J)
            if W is not None:
                Jw, err = W @ Jw, W @ err
            dq = Jw.T @ solve_damped(Jw @ Jw.T + damped, err)
            step = math.sqrt(dq.dot(dq))
            if step > 0.5:
                dq *= 0.5 / step
            q = np.minimum(np.maximum(q + dq, lower), upper)
        return IKResult(q, pos_err < POS_TOL and rot_err < ROT_TOL, pos_err, rot_err, max_iters)


# A stalled solve (ArmKinematics.ik's stall_iters) has not cut its error below this share of its value
# stall_iters iterations earlier. Calibrated on the 3,233 reach checks, executor and validation solves of
# generating two training objects of `full` on revision 4: with stall_iters=10, 74 % of all iterations
# were spent after such a stall (96 % of iterations are in solves that fail), and 11 of the 1,393 solves
# that converged had stalled first (0.8 %; a reach check then tries its restart).
STALL_GAIN = 0.9
_DAMPING = 1e-3 * np.eye(6)  # the solver's Tikhonov term; read-only, shared by every solve
_DAMPING.flags.writeable = False


@functools.lru_cache(maxsize=2)
def arm_kinematics(arm: str) -> ArmKinematics:
    return ArmKinematics(arm)
