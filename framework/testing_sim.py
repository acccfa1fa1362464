"""Conformance checks for robots, backends and tasks that a third party can run in its
own CI: ``check_robot``, ``check_backend``, ``check_task``, ``check_backends_agree``.
Each raises AssertionError with a message naming the plugin and what is wrong.

``check_backend`` runs one check per area of the Sim contract (framework.interfaces.Sim),
listed in ``BACKEND_CHECKS``: kinematics, dynamics, stepping, scene bodies, the grasp,
the F/T sensor, link contacts, hinged bodies, mechanisms, external forces and solver
iterations. Each builds its own small Sim; scene bodies stand far from the robot. Where
an engine lacks an optional method, the check accepts only the declared
UnsupportedError (``Sim.supports`` False, the message naming the Sim and the method).
Tolerances: finite differences of fk at 1e-6 rad agree with the Jacobian to 1e-3;
contact forces of a resting body equal its weight within 5 %; the motion under a known
force or torque matches the rigid-body prediction within 10-15 % (contact compliance,
finger coupling and the torque held over a cycle make up the rest).
"""
from __future__ import annotations

import math

import numpy as np

from framework.errors import UnsupportedError
from framework.geometry import quat_to_matrix
from framework.interfaces import Backend, Robot, Task
from framework.scene import Box, ConvexHull, MechLink


def _quat_err(qa, qb) -> np.ndarray:
    """Rotation vector (rad) of qa * conj(qb), quaternions (x, y, z, w)."""
    ax, ay, az, aw = qa
    bx, by, bz, bw = -qb[0], -qb[1], -qb[2], qb[3]
    e = np.array([aw * bx + ax * bw + ay * bz - az * by,
                  aw * by - ax * bz + ay * bw + az * bx,
                  aw * bz + ax * by - ay * bx + az * bw,
                  aw * bw - ax * bx - ay * by - az * bz])
    if e[3] < 0:
        e = -e
    return 2.0 * e[:3]


# ---------------------------------------------------------------------------------------
# check_backend: the Sim contract (framework.interfaces.Sim), one check per area
# ---------------------------------------------------------------------------------------
#: where the checks put scene bodies (m in B): far from every robot, so that only the
#: bodies of one check meet
_FAR = np.array((3.0, 3.0, 0.0))
_UPRIGHT = (0.0, 0.0, 0.0, 1.0)


def _label(backend: Backend, robot: Robot) -> str:
    return f"backend {backend.plugin_name or type(backend).__name__!r} with robot {robot.plugin_name!r}"


def _hold_still(sim, seconds: float) -> None:
    """Step for ``seconds`` with the true gravity and bias torques (no controller)."""
    for _ in range(max(1, int(round(seconds / sim.timestep)))):
        q, dq = sim.state()
        sim.step(sim.bias_torques(q, dq))


def _check_unsupported(sim, name: str, method: str, *args) -> None:
    """An optional method the Sim does not provide must raise the declared UnsupportedError."""
    try:
        getattr(sim, method)(*args)
    except UnsupportedError as exc:
        msg = str(exc)
        assert type(sim).__name__ in msg and method in msg, (
            f"{name}: the UnsupportedError of {method} must name the Sim and the method, got {msg!r}")
    else:
        raise AssertionError(f"{name}: supports({method!r}) is False but {method} did not raise UnsupportedError")


def _compose(a, b) -> tuple[np.ndarray, np.ndarray]:
    """Position and rotation matrix of pose a * pose b (poses (7,), quaternions x, y, z, w)."""
    Ra = quat_to_matrix(a[3:])
    return np.asarray(a[:3]) + Ra @ np.asarray(b[:3]), Ra @ quat_to_matrix(b[3:])


def _configs(robot: Robot, n: int, seed: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    home = np.asarray(robot.home, float)
    return [home + rng.uniform(-0.3, 0.3, robot.dof) for _ in range(n)]


def check_kinematics(backend: Backend, robot: Robot) -> None:
    """fk gives unit-quaternion poses; the Jacobian of the Sim and of its model equals
    central finite differences of fk (linear and angular rows); model and Sim share the
    kinematics; an unknown frame raises KeyError; arm_joint_limits holds home."""
    name = _label(backend, robot)
    n, eps, tol = robot.dof, 1e-6, 1e-3
    with backend.create(robot) as sim:
        for q in _configs(robot, 2, 3):
            for dyn, which in ((sim, "Sim"), (sim.model, "model")):
                pose = dyn.fk(q)
                assert pose.shape == (7,), f"{name}: {which} fk must return a pose (7,), got {pose.shape}"
                assert abs(np.linalg.norm(pose[3:]) - 1) < 1e-6, f"{name}: {which} fk quaternion is not unit"
                J = dyn.jacobian(q)
                assert J.shape == (6, n), f"{name}: {which} jacobian must be (6, {n}), got {J.shape}"
                Jn = np.zeros((6, n))
                for i in range(n):
                    d = np.zeros(n); d[i] = eps
                    pp, pm = dyn.fk(q + d), dyn.fk(q - d)
                    Jn[:3, i] = (pp[:3] - pm[:3]) / (2 * eps)
                    Jn[3:, i] = _quat_err(pp[3:], pm[3:]) / (2 * eps)
                for rows, part in ((slice(0, 3), "linear"), (slice(3, 6), "angular")):
                    err = np.abs(J[rows] - Jn[rows]).max()
                    assert err < tol, f"{name}: {which} {part} Jacobian rows differ from finite differences of fk by {err:.2e}"
            assert np.allclose(sim.fk(q), sim.model.fk(q), atol=1e-9), f"{name}: model fk differs from the Sim's"
        try:
            sim.fk(np.asarray(robot.home, float), "no_such_frame")
        except KeyError:
            pass
        else:
            raise AssertionError(f"{name}: fk of an unknown frame must raise KeyError")
        lo, hi = sim.arm_joint_limits()
        home = np.asarray(robot.home, float)
        assert lo.shape == hi.shape == (n,), f"{name}: arm_joint_limits must give two ({n},) arrays"
        assert np.all(lo < hi) and np.all((lo <= home) & (home <= hi)), (
            f"{name}: arm_joint_limits {lo}, {hi} must be ordered and hold the home configuration")


def check_dynamics(backend: Backend, robot: Robot) -> None:
    """The mass matrix of the Sim and of its model is symmetric positive definite,
    inverse_dynamics = M ddq + bias_torques, and the model's link factors
    (``model.mass_scale``) lie in [0.5, 1.5]."""
    name = _label(backend, robot)
    n = robot.dof
    rng = np.random.default_rng(5)
    with backend.create(robot) as sim:
        scale = np.asarray(sim.model.mass_scale, float)
        assert scale.ndim == 1 and np.all((0.5 <= scale) & (scale <= 1.5)), (
            f"{name}: model.mass_scale must hold one factor in [0.5, 1.5] per link, got {scale}")
        for q in _configs(robot, 2, 4):
            for dyn, which in ((sim, "Sim"), (sim.model, "model")):
                M = dyn.mass_matrix(q)
                assert M.shape == (n, n), f"{name}: {which} mass_matrix must be ({n}, {n}), got {M.shape}"
                assert np.allclose(M, M.T, atol=1e-9), f"{name}: {which} mass matrix is not symmetric"
                assert np.linalg.eigvalsh(M).min() > 0, f"{name}: {which} mass matrix is not positive definite"
                dq, ddq = rng.normal(0, 0.5, n), rng.normal(0, 1.0, n)
                tau = dyn.inverse_dynamics(q, dq, ddq)
                ref = M @ ddq + dyn.bias_torques(q, dq)
                assert np.allclose(tau, ref, atol=1e-6 * (1 + np.abs(ref).max())), (
                    f"{name}: {which} inverse_dynamics != M ddq + bias_torques (max diff {np.abs(tau - ref).max():.2e})")


def check_stepping(backend: Backend, robot: Robot) -> None:
    """reset/state round-trip; control_inputs agrees with state, pose, the model's
    Jacobian and bias torques; each step advances ``time`` by ``timestep``; the
    gravity-compensated robot stays where it is."""
    name = _label(backend, robot)
    n = robot.dof
    home = np.asarray(robot.home, float)
    with backend.create(robot) as sim:
        assert sim.timestep > 0, f"{name}: timestep must be > 0, got {sim.timestep}"
        q0, dq0 = home + 0.05, np.full(n, 0.1)
        sim.reset(q0, dq0)
        q, dq = sim.state()
        assert q.shape == (n,) and dq.shape == (n,), f"{name}: state must return two ({n},) arrays"
        assert np.allclose(q, q0, atol=1e-12) and np.allclose(dq, dq0, atol=1e-12), f"{name}: state differs from reset"
        cq, cdq, pose, J, b = sim.control_inputs()
        assert np.allclose(cq, q0, atol=1e-12) and np.allclose(cdq, dq0, atol=1e-12), (
            f"{name}: control_inputs' q, dq differ from state")
        ref = sim.pose()
        ref[3:] *= 1.0 if ref[6] * pose[6] + ref[3:6] @ pose[3:6] >= 0 else -1.0  # q and -q: the same rotation
        assert pose[6] >= 0 and np.allclose(pose, ref, atol=1e-9), (
            f"{name}: control_inputs' pose differs from pose() or has w < 0")
        if sim.supports("control_state"):  # the compiled cycle's hook: the same state and model
            hq, hdq, chain, hpose = sim.control_state()
            assert np.array_equal(hq, cq) and np.array_equal(hdq, cdq), f"{name}: control_state differs from control_inputs"
            ref = chain.control_queries(hq, hdq)
            assert np.array_equal(ref[1], J) and np.array_equal(ref[2], b), (
                f"{name}: control_state's chain model differs from control_inputs'")
            if hpose is not None:  # the engine's pose, scalar-first quaternion
                ref = np.concatenate((hpose[0], hpose[1][1:], hpose[1][:1]))
                ref *= np.where(np.arange(7) < 3, 1.0, 1.0 if ref[6] >= 0 else -1.0)
            else:
                ref = ref[0]
            assert np.array_equal(ref, pose), f"{name}: control_state's pose differs from control_inputs'"
        assert np.allclose(pose[:3], sim.fk(q0)[:3], atol=1e-6), f"{name}: pose() differs from fk of the state"
        assert np.allclose(J, sim.model.jacobian(q0), atol=1e-9), f"{name}: control_inputs' J is not the model's"
        assert np.allclose(b, sim.model.bias_torques(q0, dq0), atol=1e-9 * (1 + np.abs(b).max())), (
            f"{name}: control_inputs' bias torques are not the model's")
        sim.reset(home)
        t0 = sim.time
        _hold_still(sim, 5 * sim.timestep)
        assert abs(sim.time - t0 - 5 * sim.timestep) < 1e-9, f"{name}: 5 steps advanced time by {sim.time - t0}"
        q2, dq2 = sim.state()
        assert np.all(np.isfinite(q2)) and np.all(np.isfinite(dq2)), f"{name}: state not finite after step"
        drift = np.abs(q2 - home).max()
        assert drift < 0.05, f"{name}: gravity-compensated robot drifted by {drift:.3f} rad in 5 steps"


def check_scene_bodies(backend: Backend, robot: Robot) -> None:
    """Static and dynamic bodies of boxes and cylinders: a box and a cylinder come to
    rest on a table (in_contact, body_pose on the top face; the box's contact_force =
    its weight), a
    single shape's pose moves the body frame onto it, and set_friction makes a box on
    a 20 degree ramp slide (mu 0.05) as far as Coulomb's law says, where its neighbour
    (mu 1.0) sticks."""
    name = _label(backend, robot)
    top = 0.01
    table_pose = tuple(_FAR) + _UPRIGHT
    m_box = 0.5
    tilt = math.radians(20.0)
    q_ramp = (math.sin(tilt / 2), 0.0, 0.0, math.cos(tilt / 2))  # about x_B: the slope falls along -y
    ramp_at = _FAR + (0.0, 0.5, 0.0)
    normal, down = quat_to_matrix(q_ramp)[:, 2], -quat_to_matrix(q_ramp)[:, 1]
    with backend.create(robot) as sim:
        table = sim.add_box((0.1, 0.1, top), table_pose, friction=1.0)
        # dropped from 1 mm: Drake's point contact of two coplanar faces that start exactly
        # touching wedges the box on one tilted contact normal (measured: 8.2 N on 4.9 N)
        box = sim.add_box((0.02, 0.02, 0.02), tuple(_FAR + (-0.05, 0.0, top + 0.021)) + _UPRIGHT, mass=m_box,
                          friction=1.0)
        cyl = sim.add_cylinder(0.02, 0.04, tuple(_FAR + (0.05, 0.0, top + 0.021)) + _UPRIGHT, mass=0.2, friction=1.0)
        offset = (0.0, 0.0, 0.1) + _UPRIGHT
        moved = sim.add_body([Box((0.01, 0.01, 0.01), offset)], tuple(_FAR + (0.0, -0.5, 0.0)) + _UPRIGHT)
        ramp = sim.add_box((0.1, 0.3, top), tuple(ramp_at) + q_ramp, friction=1.0)
        on_ramp = [sim.add_box((0.02, 0.02, 0.02), tuple(ramp_at + (dx, 0.0, 0.0) + (top + 0.021) * normal) + q_ramp,
                               mass=0.1, friction=1.0) for dx in (-0.05, 0.05)]
        _hold_still(sim, 0.05)  # landed from the 1 mm drop
        start = [sim.body_pose(b)[:3] for b in on_ramp]
        sim.set_friction(on_ramp[1], 0.05)
        _hold_still(sim, 0.2)
        for body, what in ((box, "box"), (cyl, "cylinder")):
            assert sim.in_contact(body, table) and sim.in_contact(body), f"{name}: the {what} does not touch the table"
            pose = sim.body_pose(body)
            assert abs(pose[2] - (top + 0.02)) < 1e-3, f"{name}: the {what} rests at z = {pose[2]:.4f} m, not on the top face"
        # the box only: Drake's point contact holds a cylinder standing on a face by one
        # point whose force is not its weight (measured: 2.87 N on 1.96 N, steady)
        f = sim.contact_force(box, table)
        assert abs(f - m_box * 9.81) < 0.05 * m_box * 9.81, (
            f"{name}: contact_force of the resting box is {f:.3f} N, its weight {m_box * 9.81:.3f} N")
        assert not sim.in_contact(box, cyl), f"{name}: the box and the cylinder 0.06 m apart are reported in contact"
        assert np.allclose(sim.body_pose(table), table_pose, atol=1e-9), f"{name}: a static body moved"
        p, _ = _compose(tuple(_FAR + (0.0, -0.5, 0.0)) + _UPRIGHT, offset)
        assert np.allclose(sim.body_pose(moved)[:3], p, atol=1e-9), f"{name}: a single shape's pose must move the body frame"
        slid = [float((sim.body_pose(b)[:3] - s) @ down) for b, s in zip(on_ramp, start)]
        free = 0.5 * 9.81 * (math.sin(tilt) - 0.05 * math.cos(tilt)) * 0.2 ** 2  # m in 0.2 s at mu 0.05
        # Drake's regularised friction lets a sticking box creep (measured: 0.3-1.6 mm) and
        # a sliding one slide further the longer its step (+3 % at 1 ms, +18 % at 4 ms)
        assert abs(slid[0]) < 0.05 * free, f"{name}: a box of friction 1.0 slid {slid[0]:.4f} m down a 20 degree ramp"
        assert abs(slid[1] - free) < 0.25 * free, (
            f"{name}: after set_friction(0.05) the box slid {slid[1]:.4f} m down the ramp in 0.2 s, expected {free:.4f}")
        assert sim.in_contact(on_ramp[0], ramp), f"{name}: the sticking box left the ramp"


def check_grasp(backend: Backend, robot: Robot) -> None:
    """attach_to_ee fixes a box and a rigid body (convex hull plus a box, made with
    add_rigid_body, collisions with the robot ignored) to the end effector: they follow
    it and touch nothing; release frees the box, which then falls (or, where the engine
    declares release unsupported, raises that UnsupportedError)."""
    name = _label(backend, robot)
    pads = bool(getattr(robot, "pads", None))  # tactile pads keep touching what they hold
    cube = ConvexHull(tuple((x, y, z) for x in (-0.01, 0.01) for y in (-0.01, 0.01) for z in (-0.01, 0.01)))
    at_box, at_rigid = (0.0, 0.0, 0.1) + _UPRIGHT, (0.0, 0.0, 0.16) + _UPRIGHT
    with backend.create(robot) as sim:
        box = sim.add_box((0.01, 0.01, 0.01), tuple(_FAR) + _UPRIGHT, mass=0.05, friction=1.0)
        grip = sim.attach_to_ee(box, at_box)
        rigid = None
        if sim.supports("add_rigid_body"):
            rigid = sim.add_rigid_body(cube, [Box((0.005, 0.005, 0.005), (0.0, 0.0, 0.015) + _UPRIGHT)],
                                       mass=0.05, inertia=1e-5, friction=1.0)
            sim.attach_to_ee(rigid, at_rigid)
            sim.ignore_robot_collisions(rigid)
        _hold_still(sim, 0.05)
        ee = sim.pose()
        for body, at, what in ((box, at_box, "box"), (rigid, at_rigid, "rigid body")):
            if body is None:
                continue
            p, R = _compose(ee, at)
            got = sim.body_pose(body)
            err = np.linalg.norm(got[:3] - p)
            assert err < 1e-3, f"{name}: the attached {what} is {err * 1e3:.2f} mm from where it was attached"
            assert np.abs(quat_to_matrix(got[3:]) - R).max() < 1e-2, f"{name}: the attached {what} turned in the grasp"
            assert pads or not sim.in_contact(body), f"{name}: the attached {what} touches something"
        if not sim.supports("release"):
            _check_unsupported(sim, name, "release", grip)
            return
        z0 = sim.body_pose(box)[2]
        sim.release(grip)
        _hold_still(sim, 0.1)
        fall = z0 - sim.body_pose(box)[2]
        assert fall > 0.01, f"{name}: the released box fell only {fall:.4f} m in 0.1 s"


def check_ft_sensor(backend: Backend, robot: Robot) -> None:
    """ft_wrench: UnsupportedError for a robot without ``ft_joint``; else finite, and a
    0.5 kg payload held in the gripper adds its weight (0, 0, +m g) to the force (the
    arm holds the tool up, B axes) and no moment about the vertical."""
    name = _label(backend, robot)
    if robot.ft_joint is None:
        with backend.create(robot) as sim:
            _hold_still(sim, sim.timestep)
            try:
                sim.ft_wrench()
            except UnsupportedError:
                return
            raise AssertionError(f"{name}: ft_wrench of a robot without ft_joint must raise UnsupportedError")
    mass, at = 0.5, (0.0, 0.0, 0.05) + _UPRIGHT
    readings = []
    for payload in (False, True):
        with backend.create(robot) as sim:
            if payload:
                sim.attach_to_ee(sim.add_box((0.01, 0.01, 0.01), tuple(_FAR) + _UPRIGHT, mass=mass), at)
            q0 = np.asarray(robot.home, float)
            for _ in range(max(2, int(round(0.01 / sim.timestep)))):
                q, dq = sim.state()
                load = sim.jacobian(q)[:3].T @ np.array((0.0, 0.0, mass * 9.81)) if payload else 0.0
                # a PD through the mass matrix (computed torque, 100 1/s^2 and 20 1/s): joint
                # gains of 100 N m/rad and 10 N m s/rad drove the PR2's light wrist unstable at
                # 1 ms steps (the F/T reading grew 4-5x a step from ~7 ms on)
                sim.step(sim.bias_torques(q, dq) + load + sim.mass_matrix(q) @ (100.0 * (q0 - q) - 20.0 * dq))
            w = sim.ft_wrench()
            assert w.shape == (6,) and np.all(np.isfinite(w)), f"{name}: ft_wrench must give a finite (6,) wrench"
            readings.append(w)
    d = readings[1] - readings[0]
    assert np.abs(d[:3] - (0.0, 0.0, mass * 9.81)).max() < 0.1 * mass * 9.81 + 0.3, (
        f"{name}: a {mass} kg payload changed the F/T force by {np.round(d[:3], 3)} N, expected (0, 0, {mass * 9.81:.2f})")
    assert abs(d[5]) < 0.05, f"{name}: a vertical load changed the F/T moment about z_B by {d[5]:.3f} N m"


def check_link_contacts(backend: Backend, robot: Robot) -> None:
    """contacts_on (tactile sensing): no contacts on a free link; a box around a
    contact link gives contact points in the link frame and non-negative normal forces
    (or, where the engine declares contacts_on unsupported, that UnsupportedError)."""
    name = _label(backend, robot)
    link = robot.contact_links[-1] if getattr(robot, "contact_links", ()) else None
    with backend.create(robot) as sim:
        if not sim.supports("contacts_on"):
            _hold_still(sim, sim.timestep)
            _check_unsupported(sim, name, "contacts_on", link or robot.ee_frame)
            return
        if link is None:
            return
        _hold_still(sim, sim.timestep)
        pts, f = sim.contacts_on(link)
        assert pts.shape == (0, 3) and f.shape == (0,), f"{name}: contacts_on({link!r}) found contacts on a free link"
        sim.add_box((0.05, 0.05, 0.05), tuple(sim.pose(link)[:3]) + _UPRIGHT)
        _hold_still(sim, sim.timestep)
        pts, f = sim.contacts_on(link)
        assert len(f) > 0 and pts.shape == (len(f), 3), f"{name}: contacts_on({link!r}) misses a box around the link"
        assert np.all(np.isfinite(pts)) and np.all(f >= 0), f"{name}: contacts_on gave non-finite points or negative forces"
        assert np.linalg.norm(pts, axis=1).max() < 0.3, f"{name}: contacts_on points are not in the link's frame"


def check_hinged_bodies(backend: Backend, robot: Robot) -> None:
    """A door on a hinge with 0.5 N m of Coulomb friction: set/get of its state, a
    torque below the friction leaves it still, one above it accelerates it by
    (torque - friction) / inertia about the hinge, and the upper limit stops it."""
    name = _label(backend, robot)
    mass, half, fric, upper = 2.0, (0.2, 0.01, 0.3), 0.5, 1.0
    com = (0.2, 0.0, 0.0)
    inertia = tuple(mass / 3.0 * np.array([half[1] ** 2 + half[2] ** 2, half[0] ** 2 + half[2] ** 2,
                                           half[0] ** 2 + half[1] ** 2]))
    I_hinge = inertia[2] + mass * com[0] ** 2
    with backend.create(robot) as sim:
        if not sim.supports("add_hinged_body"):
            _check_unsupported(sim, name, "add_hinged_body", [Box(half, com + _UPRIGHT)], tuple(_FAR) + _UPRIGHT)
            return
        door = sim.add_hinged_body([Box(half, com + _UPRIGHT)], tuple(_FAR + (0.0, 0.0, 0.5)) + _UPRIGHT, mass=mass,
                                   com=com, inertia_diag=inertia, hinge_friction=fric, lower=0.0, upper=upper)
        _hold_still(sim, sim.timestep)
        sim.set_hinge_state(door, 0.2, 0.0)
        a, w = sim.hinge_state(door)
        assert abs(a - 0.2) < 1e-9 and abs(w) < 1e-9, f"{name}: hinge_state {a, w} after set_hinge_state(0.2, 0)"
        n = max(1, int(round(0.1 / sim.timestep)))
        for _ in range(n):
            sim.apply_hinge_torque(door, 0.5 * fric)
            _hold_still(sim, sim.timestep)
        a1 = sim.hinge_state(door)[0]
        assert abs(a1 - 0.2) < 1e-3, f"{name}: a torque below the hinge friction turned the door by {a1 - 0.2:.4f} rad"
        tau = 3.0
        for _ in range(n):
            sim.apply_hinge_torque(door, tau)
            _hold_still(sim, sim.timestep)
        t = n * sim.timestep
        turned, expected = sim.hinge_state(door)[0] - a1, 0.5 * (tau - fric) / I_hinge * t * t
        assert abs(turned - expected) < 0.15 * expected, (
            f"{name}: the hinge turned {turned:.4f} rad in {t} s under {tau} N m, expected {expected:.4f}")
        sim.set_hinge_state(door, upper - 0.05, 3.0)
        _hold_still(sim, 0.05)
        a2 = sim.hinge_state(door)[0]
        assert a2 <= upper + 0.01, f"{name}: the hinge passed its upper limit {upper} rad: {a2:.4f}"


def check_mechanisms(backend: Backend, robot: Robot) -> None:
    """A mechanism (a revolute link carrying a prismatic one, both limited): reset and
    states round-trip, link_pose follows the joints, apply drives a joint onto its
    limit, hold keeps a pushed joint still until released, in_contact sees a box."""
    name = _label(backend, robot)
    base = tuple(_FAR + (0.0, -1.0, 0.5)) + _UPRIGHT
    links = [MechLink([Box((0.03, 0.01, 0.01), (0.03, 0.0, 0.0) + _UPRIGHT)], "revolute", (0.0, 0.0, 1.0),
                      mass=0.1, inertia=(1e-4, 1e-4, 1e-4), limits=(-0.5, 0.5)),
             MechLink([Box((0.01, 0.01, 0.01))], "prismatic", (1.0, 0.0, 0.0), parent=0,
                      origin=(0.04, 0.0, 0.05) + _UPRIGHT, mass=0.05, inertia=(1e-5, 1e-5, 1e-5), limits=(-0.01, 0.02))]
    with backend.create(robot) as sim:
        if not sim.supports("add_mechanism"):
            _check_unsupported(sim, name, "add_mechanism", base, links)
            return
        mech = sim.add_mechanism(base, links)
        # a box by link 0's tip at +0.3 rad; the joint then turns the other way
        other = sim.add_box((0.01, 0.01, 0.01), tuple(np.asarray(base[:3]) + (0.0573, 0.0177, 0.0)) + _UPRIGHT)
        mech.reset([0.3, 0.0])
        _hold_still(sim, sim.timestep)  # contacts are known after a step
        assert mech.in_contact(other, 0) and mech.in_contact(other) and not mech.in_contact(other, 1), (
            f"{name}: Mechanism.in_contact misses the box that overlaps link 0 (or finds it at link 1)")
        mech.reset([-0.2, 0.0])
        q, v = mech.states()
        assert np.allclose(q, (-0.2, 0.0), atol=1e-12) and np.allclose(v, 0.0, atol=1e-12), (
            f"{name}: mechanism states {q}, {v} after reset([-0.2, 0])")
        p1, _ = _compose(base, (0.04 * math.cos(-0.2), 0.04 * math.sin(-0.2), 0.05) + _UPRIGHT)
        assert np.allclose(mech.link_pose(1)[:3], p1, atol=1e-6), f"{name}: link_pose does not follow the joints"
        n = max(1, int(round(0.2 / sim.timestep)))
        mech.hold(1, 10.0)
        for _ in range(n):
            mech.apply([-0.05, 1.0])
            mech.hold(1, 10.0)
            _hold_still(sim, sim.timestep)
        q, _ = mech.states()
        assert -0.5 - 0.01 <= q[0] < -0.45, f"{name}: -0.05 N m did not drive the revolute joint onto its limit: {q[0]:.4f}"
        assert abs(q[1]) < 1e-4, f"{name}: a held prismatic joint moved {q[1]:.2e} m under 1 N"
        mech.hold(1, 0.0)
        for _ in range(n):
            mech.apply([0.0, 1.0])
            _hold_still(sim, sim.timestep)
        q, _ = mech.states()
        assert 0.015 < q[1] <= 0.02 + 1e-3, f"{name}: 1 N did not drive the released prismatic joint onto its limit: {q[1]:.4f}"


def check_external_force(backend: Backend, robot: Robot) -> None:
    """apply_external_force on the end effector for one cycle changes the joint
    velocities by dt M^-1 (J_v^T F + J_w^T (r x F)), at the frame's origin (r = 0) and
    at a point r off it (or, where the engine declares it unsupported, that
    UnsupportedError)."""
    name = _label(backend, robot)
    home = np.asarray(robot.home, float)
    F, r = np.array((5.0, -3.0, 4.0)), np.array((0.0, 0.05, 0.0))
    with backend.create(robot) as sim:
        if not sim.supports("apply_external_force"):
            _check_unsupported(sim, name, "apply_external_force", F)
            return
        dqs = []
        for point in (None, None, r):
            sim.reset(home)
            if dqs:
                sim.apply_external_force(F, None if point is None else sim.pose()[:3] + point)
            sim.step(sim.bias_torques(home, 0 * home))
            dqs.append(sim.state()[1])
        J, M = sim.jacobian(home), sim.mass_matrix(home)
        for dq, moment, where in ((dqs[1], np.zeros(3), "the origin"), (dqs[2], np.cross(r, F), "an offset point")):
            expected = sim.timestep * np.linalg.solve(M, J[:3].T @ F + J[3:].T @ moment)
            err = np.abs(dq - dqs[0] - expected).max()
            assert err < 0.1 * np.abs(expected).max(), (
                f"{name}: a force at {where} changed dq by {np.round(dq - dqs[0], 5)}, expected {np.round(expected, 5)}")


def check_solver_iterations(backend: Backend, robot: Robot) -> None:
    """raise_solver_iterations never lowers the count and returns the one in effect (or
    None on an engine without an iteration count); the Sim still steps."""
    name = _label(backend, robot)
    with backend.create(robot) as sim:
        now = sim.raise_solver_iterations(1)
        if now is None:
            assert sim.raise_solver_iterations(500) is None, f"{name}: raise_solver_iterations must stay None"
        else:
            assert now >= 1, f"{name}: raise_solver_iterations(1) gave {now}"
            assert sim.raise_solver_iterations(now + 10) == now + 10, f"{name}: raise_solver_iterations did not raise"
            assert sim.raise_solver_iterations(1) == now + 10, f"{name}: raise_solver_iterations lowered the count"
        _hold_still(sim, 2 * sim.timestep)
        assert np.all(np.isfinite(sim.state()[0])), f"{name}: state not finite after raising the solver iterations"


def check_backend(backend: Backend, robot: Robot) -> None:
    """The whole Sim contract of ``backend`` with ``robot``: every check of
    ``BACKEND_CHECKS``."""
    for check in BACKEND_CHECKS:
        check(backend, robot)


def check_robot(robot: Robot | type, backend: Backend) -> None:
    """Declared attributes of a robot (dof, control rate, capabilities, valid defaults)
    and its kinematics/dynamics through ``backend``."""
    if isinstance(robot, type):
        robot = robot()
    name = f"robot {robot.plugin_name or type(robot).__name__!r}"
    assert isinstance(robot.dof, int) and robot.dof > 0, f"{name}: dof must be a positive int"
    assert robot.control_rate > 0, f"{name}: control_rate must be > 0 Hz"
    assert isinstance(robot.capabilities, tuple), f"{name}: capabilities must be a tuple"
    robot.validate()
    assert set(robot.get_params()) == set(robot.param_names()), f"{name}: get_params does not return every parameter"
    check_backend(backend, robot)


def check_task(task: Task, robot: Robot, backend: Backend, *, seed: int = 0,
               outcomes=None, onset_optional: tuple[str, ...] = ()) -> dict:
    """Run every outcome once (a short ``seed``): declared signals, finite values,
    label == outcome, onset None for successes and set for failures (except those in
    ``onset_optional``), and determinism: the same seed gives an identical trial for the
    first outcome. Returns the trials by outcome."""
    from framework.trial import Trial, is_success

    name = f"task {task.plugin_name or type(task).__name__!r}"
    trials = {}
    for outcome in outcomes or task.outcomes:
        tr = task.run(robot, backend, outcome, seed)
        assert isinstance(tr, Trial), f"{name}: run must return a Trial, got {type(tr).__name__}"
        assert tr.label == outcome, f"{name}: label {tr.label!r} != requested outcome {outcome!r}"
        missing = [s for s in task.signals if s not in tr.signals]
        assert not missing, f"{name}/{outcome}: missing declared signals {missing}"
        for s, a in tr.signals.items():
            assert np.all(np.isfinite(a)), f"{name}/{outcome}: signal {s!r} has NaN or inf"
        assert len(tr) > 1, f"{name}/{outcome}: trial has no samples"
        if is_success(outcome):
            assert tr.onset is None, f"{name}/{outcome}: a success must have onset None, got {tr.onset}"
        elif outcome not in onset_optional:
            assert tr.onset is not None, f"{name}/{outcome}: a failure needs an onset"
            assert tr.t[0] <= tr.onset <= tr.t[-1], f"{name}/{outcome}: onset {tr.onset} outside the trial"
        for key in ("robot", "task", "seed", "rate", "phases"):
            assert key in tr.meta, f"{name}/{outcome}: meta lacks {key!r}"
        trials[outcome] = tr
    first = next(iter(trials))
    again = task.run(robot, backend, first, seed)
    assert again == trials[first], f"{name}/{first}: the same seed gave a different trial (not deterministic)"
    return trials


def check_backends_agree(robot: Robot, backend_a: Backend, backend_b: Backend, n: int = 20, seed: int = 0,
                         *, tol_pos: float = 1e-5, tol_rot: float = 1e-5, tol_jac: float = 1e-5,
                         tol_rel: float = 1e-5) -> dict:
    """The true kinematics and dynamics of ``robot`` agree between two backends at ``n``
    random configurations (home + uniform +-0.5 rad per joint, fingers open):

    - end-effector pose: position within ``tol_pos`` m, orientation within ``tol_rot`` rad;
    - Jacobian at the end effector: every entry within ``tol_jac`` (m/rad and 1);
    - mass matrix and gravity torques: within ``tol_rel`` * (1 + largest entry) (kg m^2, N m).

    The defaults leave room for engines that keep some link poses in float32 (pybullet's
    ``worldLinkFramePosition``, about 1e-7 relative) while catching any modelling
    difference (a missing link inertia shows as 1e-1). Returns the largest differences
    found, by quantity."""
    name = (f"robot {robot.plugin_name!r} on backends {backend_a.plugin_name or type(backend_a).__name__!r} "
            f"and {backend_b.plugin_name or type(backend_b).__name__!r}")
    rng = np.random.default_rng(seed)
    worst = {"position": 0.0, "rotation": 0.0, "jacobian": 0.0, "mass_matrix": 0.0, "gravity": 0.0}
    sim_a = backend_a.create(robot, seed=seed)
    try:
        sim_b = backend_b.create(robot, seed=seed)
        try:
            dof = robot.dof
            home = np.asarray(getattr(robot, "home", np.zeros(dof)), float)
            for _ in range(n):
                q = home + rng.uniform(-0.5, 0.5, dof)
                pa, pb = sim_a.fk(q), sim_b.fk(q)
                Ma, Mb = sim_a.mass_matrix(q), sim_b.mass_matrix(q)
                ga, gb = sim_a.bias_torques(q, 0 * q), sim_b.bias_torques(q, 0 * q)
                diffs = {
                    "position": np.abs(pa[:3] - pb[:3]).max(),
                    "rotation": np.linalg.norm(_quat_err(pa[3:], pb[3:])),
                    "jacobian": np.abs(sim_a.jacobian(q) - sim_b.jacobian(q)).max(),
                    "mass_matrix": np.abs(Ma - Mb).max() / (1 + np.abs(Ma).max()),
                    "gravity": np.abs(ga - gb).max() / (1 + np.abs(ga).max()),
                }
                for k, v in diffs.items():
                    worst[k] = max(worst[k], float(v))
        finally:
            sim_b.close()
    finally:
        sim_a.close()
    limits = {"position": tol_pos, "rotation": tol_rot, "jacobian": tol_jac, "mass_matrix": tol_rel, "gravity": tol_rel}
    for k, v in worst.items():
        assert v <= limits[k], f"{name}: {k} differs by {v:.2e} (tolerance {limits[k]:.0e})"
    return worst


#: the checks of each simulation plugin kind; framework.testing gives each its own test id
BACKEND_CHECKS = (check_kinematics, check_dynamics, check_stepping, check_scene_bodies, check_grasp,
                  check_ft_sensor, check_link_contacts, check_hinged_bodies, check_mechanisms, check_external_force,
                  check_solver_iterations)
ROBOT_CHECKS = (check_robot,)
TASK_CHECKS = (check_task,)
