"""The simulated R1 Lite, its kinematics, objects and H2G-Place-v0."""

import dataclasses

import gymnasium as gym
import mujoco
import numpy as np
import pytest
import trimesh

import h2g_bench  # noqa: F401  (registers the envs)
from h2g_bench.data.meshes import MeshError, load_mesh
from h2g_bench.geometry import geodesic_angle, interpolate_pose, make_pose, pose_to_pos_quat, rot_z
from h2g_bench.sim.assets import convex_decomposition
from h2g_bench.sim.kinematics import arm_kinematics
from h2g_bench.sim.robot import ARMS, RobotNames
from h2g_bench.sim.scene_constants import FRICTION, TABLE_TOP_Z
from h2g_bench.sim.simulation import Simulation

R_DOWN = np.array([[0.0, 1, 0], [1, 0, 0], [0, 0, -1]])  # TCP approach straight down, closing along y


def test_pinocchio_fk_equals_mujoco_fk():
    sim = Simulation()
    rng = np.random.default_rng(0)
    for arm in ARMS:
        kin = arm_kinematics(arm)
        for _ in range(30):
            q = rng.uniform(kin.lower, kin.upper)
            sim.data.qpos[sim.qadr[arm]] = q
            mujoco.mj_kinematics(sim.model, sim.data)
            assert np.abs(sim.tcp_pose(arm) - kin.fk(q)).max() < 1e-6


def test_ik_reaches_random_reachable_poses():
    rng = np.random.default_rng(1)
    kin = arm_kinematics("left")
    ok = 0
    for _ in range(40):
        q = rng.uniform(kin.lower, kin.upper)
        T = kin.fk(q)
        res = kin.ik(T, rng=rng)
        if res.success:
            ok += 1
            assert np.linalg.norm(kin.fk(res.q)[:3, 3] - T[:3, 3]) < 2e-3
            assert np.all(res.q >= kin.lower - 1e-9) and np.all(res.q <= kin.upper + 1e-9)
    assert ok >= 36


def test_a_stalled_ik_attempt_stops_early_and_a_converging_one_is_untouched():
    """GeneratorConfig.ik_stall_iters (revision 5): an attempt out of reach ends once its error stops
    falling, long before max_iters; a solve that converges without stalling gives the same bits with or
    without the rule (the rule only reads the errors), so only failing reach checks get cheaper."""
    kin = arm_kinematics("left")
    far = make_pose(R_DOWN, [1.5, 0.3, 0.9])
    full, cut = (kin.ik(far, None, restarts=0, max_iters=80, stall_iters=s) for s in (0, 10))
    assert not full.success and not cut.success
    assert full.iterations == 80 and cut.iterations <= 40
    rng = np.random.default_rng(5)
    same = 0
    for _ in range(30):
        q = rng.uniform(kin.lower, kin.upper)
        T = kin.fk(np.clip(q + rng.normal(0, 0.3, 6), kin.lower, kin.upper))
        a, b = kin.ik(T, q, restarts=0, max_iters=80), kin.ik(T, q, restarts=0, max_iters=80, stall_iters=10)
        if b.success and b.iterations == a.iterations:
            same += 1
            assert a.success and np.array_equal(a.q, b.q) and a.pos_err == b.pos_err
        else:  # stopped early: only ever a solve that had stalled, reported as it stood
            assert b.iterations < a.iterations
    assert same >= 20


def test_unreachable_pose_gives_best_effort_not_crash():
    kin = arm_kinematics("left")
    res = kin.ik(make_pose(R_DOWN, [2.0, 0.0, 0.5]), restarts=2)
    assert not res.success and np.all(np.isfinite(res.q)) and res.pos_err > 0.5


def _pick_and_place(sim, arm, start, goal, z_grasp, R=R_DOWN):
    kin = arm_kinematics(arm)
    q = sim.arm_qpos(arm)

    def goto(T, steps, grip):
        nonlocal q
        T0 = sim.tcp_pose(arm)
        for s in np.linspace(0, 1, steps)[1:]:
            q = kin.ik(interpolate_pose(T0, T, s), q, restarts=2).q
            sim.set_arm_target(arm, q)
            sim.set_gripper(arm, grip)
            sim.step()

    above = 0.12
    goto(make_pose(R, [*start, z_grasp + above]), 30, 1)
    goto(make_pose(R, [*start, z_grasp]), 16, 1)
    for _ in range(10):
        sim.set_gripper(arm, 0)
        sim.step()
    goto(make_pose(R, [*start, z_grasp + above]), 16, 0)
    goto(make_pose(R, [*goal, z_grasp + above]), 20, 0)
    goto(make_pose(R, [*goal, z_grasp + 0.002]), 16, 0)
    for _ in range(8):
        sim.set_gripper(arm, 1)
        sim.step()
    goto(make_pose(R, [*goal, z_grasp + above]), 10, 1)
    for _ in range(20):
        sim.step()


@pytest.mark.parametrize("arm,start,goal,yaw", [("left", (0.45, 0.15), (0.40, 0.05), 0.0),
                                                ("left", (0.40, 0.25), (0.35, 0.15), 0.0),
                                                ("right", (0.45, -0.15), (0.45, -0.05), np.pi),
                                                ("right", (0.50, -0.20), (0.40, -0.10), np.pi / 2)])
def test_scripted_grasp_places_a_5cm_box_within_1cm(arm, start, goal, yaw):
    # yaw picks the symmetric grasp the arm reaches away from its wrist-roll limit (the executor
    # does the same choice automatically, see choose_arm)
    box = trimesh.creation.box([0.05, 0.05, 0.05])
    sim = Simulation(box, make_pose(None, [*start, TABLE_TOP_Z + 0.025]))
    _pick_and_place(sim, arm, start, goal, TABLE_TOP_Z + 0.025, R=rot_z(yaw) @ R_DOWN)
    p = sim.object_pose()[:3, 3]
    assert np.linalg.norm(p - [*goal, TABLE_TOP_Z + 0.025]) < 0.01


def test_finger_contacts_are_counted_as_a_loop_over_every_contact_would():
    """object_in_contact_with_fingers reads the contact arrays at once (issue 21: it runs every env step
    while the gripper is closed); over a scripted pick and place it counts what the loop did."""
    box = trimesh.creation.box([0.05, 0.05, 0.05])
    sim = Simulation(box, make_pose(None, [0.45, 0.15, TABLE_TOP_Z + 0.025]))
    step = sim.step
    counts = []

    def loop_count(arm):
        touching = set()
        for i in range(sim.data.ncon):
            c = sim.data.contact[i]
            if c.geom1 in sim.obj_geoms and c.geom2 in sim.pad_geoms[arm]:
                touching.add(c.geom2)
            elif c.geom2 in sim.obj_geoms and c.geom1 in sim.pad_geoms[arm]:
                touching.add(c.geom1)
        return len(touching)

    def checked_step(n=None):
        step(n)
        for arm in ARMS:
            counts.append((sim.object_in_contact_with_fingers(arm), loop_count(arm)))

    sim.step = checked_step
    _pick_and_place(sim, "left", (0.45, 0.15), (0.40, 0.05), TABLE_TOP_Z + 0.025, R=R_DOWN)
    fast, loop = zip(*counts)
    assert fast == loop
    assert max(fast) == 2 and min(fast) == 0


def test_pushed_box_slides_the_distance_friction_predicts():
    box = trimesh.creation.box([0.05, 0.05, 0.05])
    sim = Simulation(box, make_pose(None, [0.6, -0.45, TABLE_TOP_Z + 0.025]))  # far from the arms
    sim.step(50)
    v0 = 0.8
    a = sim.obj_qadr
    dof = sim.model.jnt_dofadr[sim.model.joint("object_free").id]
    x0 = sim.data.qpos[a]
    sim.data.qvel[dof] = v0
    sim.step(1500)
    slid = sim.data.qpos[a] - x0
    predicted = v0**2 / (2 * FRICTION * 9.81)
    assert abs(slid - predicted) / predicted < 0.15


def test_non_convex_mesh_is_decomposed_and_rests_without_sinking_or_jitter():
    mug = trimesh.boolean.difference([trimesh.creation.cylinder(0.035, 0.08),
                                      trimesh.creation.cylinder(0.028, 0.08).apply_translation([0, 0, 0.008])],
                                     engine="manifold")
    mug.apply_translation(-mug.center_mass)
    hulls = convex_decomposition(mug)
    assert len(hulls) >= 3  # a cup cannot be one convex hull
    z0 = TABLE_TOP_Z - mug.bounds[0, 2] + 0.002
    sim = Simulation(mug, make_pose(None, [0.55, -0.4, z0]))
    sim.step(500)
    z1 = sim.object_pose()[2, 3]
    sim.step(500)
    z2 = sim.object_pose()[2, 3]
    assert abs(z1 - (z0 - 0.002)) < 0.003  # rests on the table, not sunk
    assert abs(z2 - z1) < 5e-4 and np.linalg.norm(sim.data.qvel[-6:]) < 0.01  # and stays still


def test_broken_mesh_file_is_named(tmp_path):
    bad = tmp_path / "broken.obj"
    bad.write_text("this is not a mesh\n")
    with pytest.raises(MeshError, match="broken.obj"):
        load_mesh(bad)
    flat = tmp_path / "flat.obj"
    flat.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3\nf 2 4 3\n")
    with pytest.raises(MeshError, match="flat.obj"):
        load_mesh(flat)
    with pytest.raises(MeshError, match="missing.stl"):
        load_mesh(tmp_path / "missing.stl")


# ----------------------------------------------------------------------------- the env
@pytest.fixture
def env(smoke_root):
    e = gym.make("H2G-Place-v0", dataset=smoke_root)
    yield e
    e.close()


def test_env_passes_gymnasium_checker(smoke_root):
    from gymnasium.utils.env_checker import check_env

    e = gym.make("H2G-Place-v0", dataset=smoke_root).unwrapped
    check_env(e, skip_render_check=True)
    e.close()


def test_namespaced_id_and_demo_in_info(env, smoke):
    e2 = gym.make("h2g_bench/H2G-Place-v0", dataset=smoke.root)
    ep_id = smoke.episode_ids("test")[0]
    obs, info = e2.reset(seed=0, options={"episode": ep_id})
    assert info["episode_id"] == ep_id and "gripper_poses" not in info["demo"].arrays
    assert e2.observation_space.contains(obs)
    e2.close()


def test_seeded_resets_and_actions_are_deterministic(env, smoke):
    ep_id = smoke.episode_ids("test")[0]

    def rollout():
        obs, _ = env.reset(seed=3, options={"episode": ep_id})
        base = env.unwrapped
        T = base.sim.tcp_pose(base.arm)
        out = []
        for i in range(15):
            T2 = T.copy()
            T2[2, 3] -= 0.004 * i
            obs, *_ = env.step(np.concatenate([pose_to_pos_quat(T2), [1.0]]))
            out.append(np.concatenate([obs["left_qpos"], obs["right_qpos"], obs["object_pose"]]))
        return np.array(out), base.sim.get_state()

    a, sa = rollout()
    b, sb = rollout()
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(sa, sb)


def test_rendering_does_not_change_dynamics(smoke):
    pytest.importorskip("OpenGL")
    ep_id = smoke.episode_ids("test")[0]
    states = []
    for mode in (None, "rgb_array"):
        e = gym.make("H2G-Place-v0", dataset=smoke.root, render_mode=mode)
        e.reset(seed=1, options={"episode": ep_id})
        base = e.unwrapped
        T = base.sim.tcp_pose(base.arm)
        for _ in range(10):
            e.step(np.concatenate([pose_to_pos_quat(T), [0.5]]))
            frame = e.render()
            if mode:
                assert frame.shape == (480, 640, 3) and frame.std() > 1
        states.append(base.sim.get_state())
        e.close()
    np.testing.assert_array_equal(states[0], states[1])


def test_bad_actions_raise_and_leave_state_unchanged(env, smoke):
    env.reset(seed=0, options={"episode": smoke.episode_ids("test")[0]})
    sim = env.unwrapped.sim
    before = sim.get_state()
    for bad in (np.full(8, np.nan), np.zeros(7), np.array([0.4, 0, 1, 0, 0, 0, 0, 1.0])):
        with pytest.raises(ValueError):
            env.step(bad)
    np.testing.assert_array_equal(sim.get_state(), before)


def test_unreachable_target_reports_ik_failure(env, smoke):
    env.reset(seed=0, options={"episode": smoke.episode_ids("test")[0]})
    _, _, _, _, info = env.step(np.array([2.5, 0.0, 0.5, 1, 0, 0, 0, 1.0]))
    assert info["ik_failure"] is True


def test_joint_position_mode(smoke):
    e = gym.make("H2G-Place-v0", dataset=smoke.root, control_mode="joint_pos")
    obs, _ = e.reset(seed=0, options={"episode": smoke.episode_ids("test")[0]})
    act = np.concatenate([obs["left_qpos"], [1.0], obs["right_qpos"], [1.0]])
    act[1] += 0.2
    for _ in range(20):
        obs, *_ = e.step(act)
    assert abs(obs["left_qpos"][1] - act[1]) < 0.02
    e.close()


def test_oracle_replay_through_the_executor_succeeds(env, smoke):
    from h2g_bench.plan import umi_plan
    from h2g_bench.sim.executor import execute

    ep = smoke.load(smoke.episode_ids("test")[0])
    res = execute(env, umi_plan(ep), ep, seed=0)
    m = res.metrics
    assert res.status == "ok" and m["success"] and m["goa_deg"] < 1e-6
    assert m["ts"] > 0.85 and m["topa_deg"] < 20
    traj = res.trajectory
    assert traj["tcp_poses"].shape[0] == traj["object_poses"].shape[0] > 50
    assert geodesic_angle(res.trajectory["object_poses"][-1][:3, :3], ep.target_pose[:3, :3]) < 0.35


def test_the_arm_choice_without_its_full_report_picks_the_same_arm_and_grasp_from_fewer_solves(smoke, monkeypatch):
    """The executor (runs, the generator's oracle replay) keeps the outcome, not the report, so it skips the
    solves that cannot change the choice (choose_arm(exhaustive=False)); the arm and grasp symmetry must be
    the full search's, including plans that one arm or neither follows (there the flip is searched too)."""
    from h2g_bench.plan import umi_plan
    from h2g_bench.sim import kinematics
    from h2g_bench.sim.executor import choose_arm, flipped

    solves = [0]
    ik = kinematics.ArmKinematics.ik

    def counting(self, *a, **k):
        solves[0] += 1
        return ik(self, *a, **k)

    monkeypatch.setattr(kinematics.ArmKinematics, "ik", counting)
    plans = []
    for eid in smoke.episode_ids("test")[:4]:
        plan = umi_plan(smoke.load(eid))
        far = plan.poses.copy()
        far[:, 0, 3] += 0.35  # beyond both arms' reach: every candidate fails, the flip pass runs
        rolled = plan.poses.copy()
        rolled[:, :3, :3] = rolled[:, :3, :3] @ rot_z(np.radians(150))[:3, :3]
        plans += [plan, flipped(plan), dataclasses.replace(plan, poses=far, grasp_pose=far[0]),
                  dataclasses.replace(plan, poses=rolled, grasp_pose=rolled[0])]
    counts = {True: 0, False: 0}  # the solves of the dataset's own plans, both arms
    for i, plan in enumerate(plans):
        for arms in (ARMS, ARMS[::-1], ARMS[:1]):
            chosen = {}
            for exhaustive in (True, False):
                solves[0] = 0
                arm, flip, report = choose_arm(plan, rng=np.random.default_rng(i), arms=arms, exhaustive=exhaustive)
                if i % 4 == 0 and len(arms) == 2:
                    counts[exhaustive] += solves[0]
                chosen[exhaustive] = (arm, flip)
                assert exhaustive or sum(1 for v in report.values() if v.get("cut")) <= 1
            assert chosen[True] == chosen[False], (i, arms)
    assert counts[False] < 0.8 * counts[True], counts


def test_names_are_consistent():
    n = RobotNames("left")
    assert n.joints[0] == "left_arm_joint1" and n.tcp_site == "left_tcp"


def test_a_reused_scene_executes_bit_for_bit_like_a_freshly_compiled_one(smoke):
    """Scenes are compiled once per object and env (issue 21); moving them to another episode's poses
    must leave every trajectory exactly as a fresh compile gives it, in any order of episodes."""
    from h2g_bench.envs.place import PlaceEnv
    from h2g_bench.plan import umi_plan
    from h2g_bench.sim.executor import execute

    order = ["test-000-00", "test-000-01", "test-001-00", "test-000-00"]
    reused = PlaceEnv(dataset=smoke)
    for eid in order:
        ep = smoke.load(eid)
        a = execute(PlaceEnv(dataset=smoke), umi_plan(ep), ep, seed=3).trajectory
        b = execute(reused, umi_plan(ep), ep, seed=3).trajectory
        for k in ("object_poses", "tcp_poses", "closed"):
            assert np.array_equal(a[k], b[k]), (eid, k)
    assert len(reused._scenes) == 2  # test-000 compiled once for its three episodes


def test_making_an_env_never_generates_data_and_fails_early_on_bad_names(smoke, tmp_path, monkeypatch):
    """gym.make on a suite that is not cached names the command to run (issue 22, item 8), and a split
    typo fails at make, not at the first reset."""
    import gymnasium as gym

    monkeypatch.setenv("H2G_BENCH_CACHE", str(tmp_path / "empty-cache"))
    with pytest.raises(FileNotFoundError, match="h2g-bench data generate --suite mini"):
        gym.make("H2G-Place-v0", suite="mini", split="train")  # training data is never committed
    gym.make("H2G-Place-v0", suite="mini").close()  # its evaluation splits are: the committed pack serves
    assert not (tmp_path / "empty-cache" / "datasets").exists() or not any((tmp_path / "empty-cache" / "datasets").iterdir())
    with pytest.raises(ValueError, match="split 'tset' is not in"):
        gym.make("H2G-Place-v0", dataset=smoke.root, split="tset")
    with pytest.raises(ValueError, match="unknown suite 'minni'"):
        gym.make("H2G-Place-v0", suite="minni")


def _hovering_plan(ep, up: float = 0.30, slow: float = 3.0):
    """The demonstration's gripper path 30 cm higher and slower: out of reach at almost every step."""
    from h2g_bench.plan import umi_plan

    p = umi_plan(ep)
    p.poses[:, 2, 3] += up
    p.grasp_pose = p.grasp_pose.copy()
    p.grasp_pose[2, 3] += up
    p.timestamps = p.timestamps * slow
    return p


def test_an_ik_retry_budget_bounds_what_an_unreachable_plan_costs_and_changes_nothing_below_it(smoke_root, smoke):
    from h2g_bench.plan import umi_plan
    from h2g_bench.sim.executor import execute

    ep = smoke.load(smoke.episode_ids("test")[0])
    runs = {}
    for budget in (None, 24):
        e = gym.make("H2G-Place-v0", dataset=smoke_root, ik_retry_budget=budget)
        hover = execute(e, _hovering_plan(ep), ep, seed=0)
        retries = e.unwrapped._ik_retries
        oracle = execute(e, umi_plan(ep), ep, seed=0)
        runs[budget] = (hover, retries, oracle, e.unwrapped._ik_retries)
        e.close()
    (h_free, r_free, o_free, or_free), (h_cap, r_cap, o_cap, or_cap) = runs[None], runs[24]
    assert h_free.status == h_cap.status == "ik_failure"
    assert r_free > 100 and r_cap == 24  # every failing step retried, against the budget
    assert or_free == or_cap < 24  # a plan the arm follows stays under the budget: bit-identical execution
    for k in o_free.trajectory:
        np.testing.assert_array_equal(o_free.trajectory[k], o_cap.trajectory[k])
    with pytest.raises(ValueError, match="ik_retry_budget"):
        gym.make("H2G-Place-v0", dataset=smoke_root, ik_retry_budget=-1)


def test_the_ik_solve_is_numpys_solve_bit_for_bit():
    from h2g_bench.sim.kinematics import solve_damped

    rng = np.random.default_rng(0)
    for _ in range(500):
        J = rng.normal(size=(6, 6)) * rng.uniform(0.01, 3)
        A, b = J @ J.T + 1e-3 * np.eye(6), rng.normal(size=6)
        assert np.array_equal(solve_damped(A, b), np.linalg.solve(A, b))
