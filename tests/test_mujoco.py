"""The MuJoCo backend: the Sim contract (framework.testing_sim.BACKEND_CHECKS) with every
registered robot, agreement with pybullet on the true kinematics and dynamics, the
grasp without offset, parameter errors, the peg and door tasks' outcomes on the Franka,
and the committed MJCF files (up to date; compiling to the converted model bit for bit)."""
import numpy as np
import pytest

from framework import registry
from framework.errors import ConfigError
from framework.testing_sim import BACKEND_CHECKS, check_backends_agree, check_task
from plugins.backends.mujoco import MuJoCoBackend
from plugins.backends.pybullet import PyBulletBackend
from plugins.robots.franka import Franka
from plugins.tasks.peg import PegTask

ROBOTS = registry.available("robot")


@pytest.mark.parametrize("check", BACKEND_CHECKS, ids=lambda c: c.__name__)
@pytest.mark.parametrize("name", ROBOTS)
def test_backend_checks(name, check):
    check(MuJoCoBackend(), registry.get("robot", name)())


@pytest.mark.parametrize("name", ROBOTS)
def test_agrees_with_pybullet(name):
    """MuJoCo loads the committed MJCF, pybullet the URDF it was generated from: FK, Jacobian,
    M and g agree to rounding (measured 6e-16 (TX90) to 2.1e-15 (Baxter), as before the MJCF)."""
    worst = check_backends_agree(registry.get("robot", name)(), MuJoCoBackend(), PyBulletBackend(), n=8,
                                 tol_pos=1e-9, tol_rot=1e-9, tol_jac=1e-9, tol_rel=1e-9)
    assert max(worst.values()) < 1e-9


def test_agrees_with_drake():
    """Measured on the Franka: FK and J 1e-15, M and g 2e-10 (Drake gives the URDF's
    massless links 1e-9 kg)."""
    from plugins.backends.drake import DrakeBackend

    worst = check_backends_agree(Franka(), MuJoCoBackend(), DrakeBackend(), n=4, tol_pos=1e-9, tol_rot=1e-9,
                                 tol_jac=1e-9, tol_rel=1e-8)
    assert max(worst.values()) < 1e-8


def test_model_is_perturbed_like_pybullet():
    """The same seed draws the same link factors on both engines."""
    a, b = MuJoCoBackend().create(Franka(), seed=3), PyBulletBackend().create(Franka(), seed=3)
    sa, sb = a.model.mass_scale, b.model.mass_scale
    assert np.any(sa != 1.0)
    assert np.allclose(sa[sa != 1.0], sb[sb != 1.0])
    q = np.asarray(Franka().home) + 0.1
    assert np.allclose(a.model.mass_matrix(q), b.model.mass_matrix(q), atol=1e-9)
    b.close()


def test_grasp_has_no_offset():
    """A held body moves with the link exactly: its pose equals ee * grasp pose."""
    sim = MuJoCoBackend().create(Franka())
    peg = sim.add_cylinder(0.004, 0.04, mass=0.02, friction=1.0)
    at = (0.0, 0.0, 0.01, 0.0, 0.0, 0.0, 1.0)
    sim.attach_to_ee(peg, at)
    for _ in range(50):
        q, dq = sim.state()
        sim.step(sim.bias_torques(q, dq) + 2.0)
    ee = sim.pose()
    R = sim.fk(sim.state()[0])  # same frame from the query model
    assert np.allclose(ee, R, atol=1e-9)
    from framework.testing_sim import _compose  # noqa: the check suite's pose product
    p, _ = _compose(ee, at)
    assert np.linalg.norm(sim.body_pose(peg)[:3] - p) < 1e-9


def test_bad_parameters_are_named():
    with pytest.raises(ConfigError, match="integrator"):
        MuJoCoBackend(integrator="verlet").create(Franka())
    with pytest.raises(ConfigError, match="contact_impedance"):
        MuJoCoBackend(contact_impedance=(0.9, 1.2)).create(Franka())
    with pytest.raises(ConfigError, match="timestep"):
        MuJoCoBackend(timestep=0.0007).create(Franka())
    with pytest.raises(ConfigError, match="tolerance"):
        MuJoCoBackend(tolerance=0.0).create(Franka())


def test_solver_tolerance_reaches_the_model():
    """The backend's solver tolerance is MuJoCo's (its 1e-8 stopped the Newton solver at
    wrong solutions on the key lock's contacts: tests/test_key_task.py's force ripple)."""
    for backend, tol in ((MuJoCoBackend(), 1e-12), (MuJoCoBackend(tolerance=1e-9), 1e-9)):
        sim = backend.create(Franka())
        sim.state()  # builds the world
        assert sim.m.opt.tolerance == pytest.approx(tol)


@pytest.fixture(scope="module")
def peg_trials():
    task, robot, backend = PegTask(), Franka(), MuJoCoBackend()
    return {o: task.run(robot, backend, o, 0) for o in ("success", "obstructed", "blocked")}


def test_peg_success_inserts(peg_trials):
    """Measured: 8.4 mm deep (pybullet 8.4 mm); the press force drops once inside."""
    tr = peg_trials["success"]
    assert tr.meta["final_tip_depth"] > 0.004
    fz = tr["wrench_S"][:, 2]
    assert fz.min() < -0.5 * PegTask().push_force
    assert abs(np.median(fz[-200:])) < 0.3 * PegTask().push_force


def test_peg_failures_not_inserted(peg_trials):
    """Measured: obstructed 2.2 mm, blocked 0.3 mm (pybullet 2.5 and 0.3 mm)."""
    for o in ("obstructed", "blocked"):
        tr = peg_trials[o]
        assert tr.meta["final_tip_depth"] < 0.004, o
        assert np.median(tr["wrench_S"][-200:, 2]) < -0.3 * PegTask().push_force, o
    assert peg_trials["blocked"].meta["final_tip_depth"] < 0.001


def test_door_outcomes():
    """The kitchen cabinet on the Franka, as tests/test_door_task.py checks it on pybullet.
    Measured: success 31.5 deg of 30 (pybullet 31.6), locked 0.2 deg at 45 N, collision
    stops at the post 9.3 deg (9.2 deg)."""
    from plugins.tasks.door import DoorTask

    deg = np.pi / 180
    task = DoorTask(mechanism="kitchen_cabinet_1", speed=0.1, open_angle=30 * deg,
                    collision_angle_range=(6 * deg, 18 * deg))
    trials = check_task(task, Franka(), MuJoCoBackend(), seed=0)
    assert abs(trials["success"].meta["final_angle"] - 30 * deg) < 6 * deg
    locked = trials["locked"]
    assert locked.meta["max_angle"] < 0.5 * deg
    assert np.linalg.norm(locked["wrench_B"][-200:, :3], axis=1).mean() > 0.8 * DoorTask().max_force
    m = trials["collision"].meta
    assert abs(m["angle_at_onset"] - m["post_angle"]) < 1.0 * deg
    assert abs(m["final_angle"] - m["post_angle"]) < 1.5 * deg


def test_engine_warnings_are_python_warnings(tmp_path, monkeypatch):
    """An unstable step warns through Python, and MuJoCo writes no MUJOCO_LOG.TXT."""
    monkeypatch.chdir(tmp_path)
    sim = MuJoCoBackend().create(Franka())
    with pytest.warns(RuntimeWarning, match="mujoco: .*unstable"):
        for _ in range(3):
            sim.step(np.full(7, 1e12))
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


def _model_arrays(m) -> dict:
    return {k: getattr(m, k) for k in dir(m) if not k.startswith("_") and isinstance(getattr(m, k), np.ndarray)}


def test_committed_mjcf_files_are_up_to_date():
    """models/<robot>.xml, one per registered robot, equal a fresh regeneration byte for byte."""
    import os

    from plugins.backends.mujoco import mjcf

    fresh = mjcf.generate_all()
    assert sorted(fresh) == sorted(f"{name}.xml" for name in ROBOTS)
    assert sorted(f for f in os.listdir(mjcf.MODELS_DIR) if f.endswith(".xml")) == sorted(fresh)
    for name, text in fresh.items():
        with open(os.path.join(mjcf.MODELS_DIR, name), encoding="utf-8") as f:
            assert f.read() == text, f"{name} is stale: run {mjcf.COMMAND}"


@pytest.mark.parametrize("name", ROBOTS)
def test_mjcf_compiles_to_the_converted_model(name):
    """The committed file and the URDF conversion give the same MjModel, every array bit for
    bit (MuJoCo's own writer, at 6 digits, moves UR5e's inertial frames by 6e-7)."""
    from plugins.backends.mujoco.model import converted_spec, mjcf_path, robot_spec

    robot = registry.get("robot", name)()
    assert mjcf_path(robot) is not None
    a, b = _model_arrays(robot_spec(robot).compile()), _model_arrays(converted_spec(robot).compile())
    assert a.keys() == b.keys() and {"body_iquat", "body_inertia", "geom_size", "jnt_range"} <= a.keys()
    differ = [k for k in a if a[k].shape != b[k].shape or not np.array_equal(a[k], b[k], equal_nan=True)]
    assert not differ


def test_robot_without_mjcf_is_converted():
    """A third-party robot (the template's arm, a subclass of a registered one) has no MJCF
    file: its URDF is converted."""
    from plugins._templates.robot_template import Arm6
    from plugins.backends.mujoco.model import mjcf_path

    assert mjcf_path(Arm6()) is None

    class Hand(Franka):  # a subclass may change the model: no committed file for it
        contact_links = ("panda_hand",)

    assert mjcf_path(Franka()) is not None and mjcf_path(Hand()) is None
    sim = MuJoCoBackend().create(Arm6())
    assert sim.fk(np.zeros(Arm6().dof)).shape == (7,)


def test_mjcf_writer_refuses_what_it_cannot_write():
    import mujoco

    from plugins.backends.mujoco import mjcf
    from plugins.backends.mujoco.model import converted_spec

    spec = converted_spec(Franka())
    spec.joints[0].stiffness = [10.0, 0.0, 0.0]
    with pytest.raises(ValueError, match="stiffness"):
        mjcf.write(spec, "", "/")
    spec = converted_spec(Franka())
    spec.add_actuator(name="a", target="panda_joint1").trntype = mujoco.mjtTrn.mjTRN_JOINT
    with pytest.raises(ValueError, match="actuators"):
        mjcf.write(spec, "", "/")


def test_mjcf_writer_is_exact_for_fields_the_robots_leave_at_default():
    """Damping, friction, contact parameters, gravity compensation and a site, with values
    that need all 17 digits, survive the writer bit for bit."""
    import mujoco

    from plugins.backends.mujoco import mjcf
    from plugins.backends.mujoco.model import converted_spec
    from plugins.robots.ur import UR5e

    spec = converted_spec(UR5e())
    j, g = spec.joints[1], spec.geoms[0]
    j.damping, j.frictionloss, j.armature, j.ref = [0.3 / 7, 0.0, 0.0], 0.1 / 3, 0.01 / 3, 0.1 / 3
    j.limited = mujoco.mjtLimited.mjLIMITED_FALSE
    g.friction, g.solref, g.margin, g.condim = [0.7 / 3, 0.001, 1e-5], [0.01 / 3, 1.1], 1e-3 / 3, 4
    spec.bodies[3].gravcomp = 0.5
    spec.bodies[3].add_site(name="s", pos=[0.1 / 3, 0, 0], quat=[0.6, 0.8, 0, 0], size=[0.01 / 3, 0, 0])
    a = _model_arrays(mujoco.MjSpec.from_string(mjcf.write(spec, "test", "/")).compile())
    model = spec.compile()
    assert model.nsite == 1 and model.jnt_limited[1] == 0 and model.geom_condim[0] == 4  # the edits took
    b = _model_arrays(model)
    assert [k for k in a if not np.array_equal(a[k], b[k], equal_nan=True)] == []


@pytest.mark.parametrize("cone", ["pyramidal", "elliptic"])
def test_contact_stiffness_is_in_newtons_per_metre(cone):
    """A body's contact_stiffness (N/m) and contact_damping (N s/m) as the Sim contract
    states them, per contact point, whatever the mass on it: boxes of 0.05 and 5 kg rest on
    a 5000 N/m pad (4 contact points each) m g / (4 K) deep; moving down at 1 cm/s adds
    4 C v to the force. (MuJoCo's direct solref alone would be mass-normalised: the 5 kg
    box would sink 100 times deeper than the 0.05 kg one.)"""
    import mujoco

    K, C, g = 5000.0, 20.0, 9.81
    for mass in (0.05, 5.0):
        sim = MuJoCoBackend(cone=cone).create(Franka())
        pad = sim.add_box((0.1, 0.1, 0.02), (2.0, 0, -0.02, 0, 0, 0, 1), contact_stiffness=K, contact_damping=C)
        box = sim.add_box((0.02, 0.02, 0.02), (2.0, 0, 0.02, 0, 0, 0, 1), mass=mass)
        for _ in range(1000):
            sim.step(np.zeros(7))
        n = len(sim._contacts(sim._bodies_of(box), sim._bodies_of(pad)))
        depth = 0.02 - sim.body_pose(box)[2]
        assert n == 4
        assert depth == pytest.approx(mass * g / (n * K), rel=0.01), (mass, depth)
        f0 = sim.contact_force(box, pad)
        sim.d.qvel[sim.m.jnt_dofadr[sim.m.joint(f"{sim._bodies[box].name}_free").id] + 2] = -0.01
        mujoco.mj_forward(sim.m, sim.d)
        if mass > 1:  # the constraint's own inertia (1 % of the mass) takes its share of a light box's force
            assert sim.contact_force(box, pad) - f0 == pytest.approx(n * C * 0.01, rel=0.05)


def test_compliant_pair_parameters_from_the_pair_mass():
    """The conversion itself: the static spring k' d / R and the damper b' / R of MuJoCo's
    soft constraint (R = factor (1 - d) / d A0) give back the N/m and N s/m asked for."""
    import mujoco

    from plugins.backends.mujoco.compliance import direct_solref, normal_factor

    for cone in (mujoco.mjtCone.mjCONE_PYRAMIDAL, mujoco.mjtCone.mjCONE_ELLIPTIC):
        for a0 in (0.2, 2000.0):
            ref, imp = direct_solref(1e4, 50.0, a0, 0.3, cone=cone)
            d = imp[0]
            R = normal_factor(0.3, cone, 3, 1.0) * (1 - d) / d * a0
            assert (-ref[0] / d**2) * d / R == pytest.approx(1e4) and (-ref[1] / d) / R == pytest.approx(50.0)
            assert 1 / R >= 0.01 / a0 * (1 - 1e-9)  # the added inertia: at least 1 % of the pair's mass
    with pytest.raises(ValueError, match="stiffness > 0"):
        direct_solref(-1.0, 0.0, 1.0, 0.3, cone=mujoco.mjtCone.mjCONE_PYRAMIDAL)


def test_light_parts_get_contacts_of_min_contact_stiffness():
    """A 1 g box pressed with 1 N onto a table: MuJoCo's default contact would give it
    a 0.84 mm sink (measured); the backend shortens its contacts' time constant (and
    the physics step with it) to ``min_contact_stiffness`` per contact point. A world
    without movable scene bodies keeps the backend's step."""
    backend = MuJoCoBackend()
    sim = backend.create(Franka())
    table = sim.add_box((0.1, 0.1, 0.02), (2.0, 0, -0.02, 0, 0, 0, 1))
    box = sim.add_box((0.005, 0.005, 0.005), (2.0, 0, 0.005, 0, 0, 0, 1), mass=0.001)
    F = 1.0
    sim.state()  # builds the world
    for _ in range(300):
        sim.d.xfrc_applied[sim._bodies[box].bodies[0], 2] = -F
        sim.step(np.zeros(7))
    n = len(sim._contacts(sim._bodies_of(box), sim._bodies_of(table)))
    sink = 0.005 - sim.body_pose(box)[2]
    assert sim.substeps > 1 and sim.m.opt.timestep * sim.substeps == pytest.approx(sim.timestep)
    assert n == 4 and sink == pytest.approx((F + 0.001 * 9.81) / (n * backend.min_contact_stiffness), rel=0.05), sink
    assert np.min(sim.m.pair_solref[:, 0]) >= 2 * sim.m.opt.timestep * (1 - 1e-9)
    bare = MuJoCoBackend().create(Franka())
    bare.add_box((0.1, 0.1, 0.02), (2.0, 0, -0.02, 0, 0, 0, 1))
    bare.step(np.zeros(7))
    assert bare.substeps == 1 and bare.m.npair == 0 and bare.m.opt.timestep == pytest.approx(1e-3)


@pytest.mark.parametrize("cone", ["pyramidal", "elliptic"])
def test_held_body_on_static_bodies_is_min_contact_stiffness_per_point(cone):
    """A held box (friction 1) pressed 0.5 mm into a static table of two boxes (0.4) and
    a static wall (0.2): every contact point is the spring ``min_contact_stiffness`` N/m
    with the damper critical for the box's mass estimate 1 / A0 (k' d / R and b' / R of
    its constraint rows, see ``compliance``) and the smaller friction. The table's
    contacts are MuJoCo's own (no explicit pair: the broad-phase keeps them), the wall's
    other friction an explicit pair; after the release the box's geoms are back to the
    backend's parameters."""
    import mujoco

    from plugins.backends.mujoco.model import friction_priority

    backend = MuJoCoBackend(cone=cone)
    sim = backend.create(Franka())
    sim.state()
    x, y, z = sim.pose(sim.robot.ee_frame)[:3]
    z0, pen = z - 0.06, 0.0005
    table = [sim.add_box((0.1, 0.2, 0.02), (x + dx, y, z0 - 0.02, 0, 0, 0, 1), friction=0.4) for dx in (-0.1, 0.1)]
    wall = sim.add_box((0.02, 0.1, 0.008), (x + 0.03 - pen, y, z0 + 0.01, 0, 0, 0, 1), friction=0.2)
    box = sim.add_box((0.01, 0.01, 0.01), (x, y, z0 + 0.01 - pen, 0, 0, 0, 1), mass=0.05, friction=1.0)
    sim.attach_to_ee(box)
    sim.state()
    m, d = sim.m, sim.d
    mujoco.mj_forward(m, d)
    names = {m.geom(int(g)).name for g in (m.pair_geom1[0], m.pair_geom2[0])} if m.npair else set()
    assert m.npair == 1 and names == {f"{sim._bodies[box].name}_g0", f"{sim._bodies[wall].name}_g0"}, (m.npair, names)
    k = backend.min_contact_stiffness
    a0 = float(m.body_invweight0[sim._bodies[box].bodies[0], 0])
    seen = {}
    for c in sim._contacts(sim._bodies_of(box), None):
        con = d.contact[c]
        other = ({int(m.geom_bodyid[g]) for g in con.geom} - set(sim._bodies[box].bodies)).pop()
        a = con.efc_address
        rows = slice(a, a + 2 * (con.dim - 1)) if cone == "pyramidal" else slice(a, a + 1)
        inv_r = float(np.sum(1.0 / d.efc_R[rows]))
        assert d.efc_KBIP[a, 0] * d.efc_KBIP[a, 2] * inv_r == pytest.approx(k, rel=1e-6)
        assert d.efc_KBIP[a, 1] * inv_r == pytest.approx(2.0 * np.sqrt(k / a0), rel=1e-6)
        seen.setdefault(other, set()).add(round(float(con.friction[0]), 9))
    bid = {sim._bodies[b].bodies[0]: b for b in table + [wall]}
    assert {bid[o]: f for o, f in seen.items()} == {table[0]: {0.4}, table[1]: {0.4}, wall: {0.2}}
    sim.release(box)
    g = sim.m.geom(f"{sim._bodies[box].name}_g0").id
    assert sim.m.geom_priority[g] == friction_priority(1.0) and sim.m.geom_friction[g, 0] == 1.0
    assert list(sim.m.geom_solref[g]) == pytest.approx(list(sim._solref))
