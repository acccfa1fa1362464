"""UR5e, UR10e and Stäubli TX90 on pybullet: conformance, the generated URDFs against
the published kinematics and masses, the gripper, and each robot's sensor signals."""
import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from framework.errors import ConfigError, UnsupportedError
from framework.interfaces import Recording
from framework.testing_sim import check_robot
from plugins.backends.pybullet import PyBulletBackend
from plugins.robots import urdf_writer
from plugins.robots.tx90 import TX90
from plugins.robots.estimation import quat_to_matrices
from plugins.robots.ur import UR5e, UR10e

ROBOTS = (UR5e, UR10e, TX90)

# -- published figures (UR's DH table, staubli_tx90_support), typed here independently of the generator
DH = {  # d, a, alpha (standard DH)
    "ur5e": [(0.1625, 0, math.pi / 2), (0, -0.425, 0), (0, -0.3922, 0), (0.1333, 0, math.pi / 2),
             (0.0997, 0, -math.pi / 2), (0.0996, 0, 0)],
    "ur10e": [(0.1807, 0, math.pi / 2), (0, -0.6127, 0), (0, -0.57155, 0), (0.17415, 0, math.pi / 2),
              (0.11985, 0, -math.pi / 2), (0.11655, 0, 0)],
}
MASSES = {
    "ur5e": [3.761, 8.058, 2.846, 1.37, 1.3, 0.365],
    "ur10e": [7.369, 13.051, 3.989, 2.1, 1.98, 0.615],
    "tx90": [16.935, 12.987, 7.502, 4.540, 0.569, 0.031],
}
TX90_ORIGINS = [(0, 0, 0.478), (0.050, 0, 0), (0, 0.050, 0.425), (0, 0, 0), (0, 0, 0.425), (0, 0, 0.100)]
TX90_AXES = "zyyzyz"


def _hom(R=np.eye(3), p=(0, 0, 0)):
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p
    return T


def _rot(axis, a):
    c, s = math.cos(a), math.sin(a)
    return {"x": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]),
            "y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
            "z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])}[axis]


def dh_flange(dh, q):
    T = np.eye(4)
    for (d, a, alpha), qi in zip(dh, q):
        T = T @ _hom(_rot("z", qi)) @ _hom(p=(0, 0, d)) @ _hom(p=(a, 0, 0)) @ _hom(_rot("x", alpha))
    return T


def tx90_flange(q):
    T = np.eye(4)
    for o, ax, qi in zip(TX90_ORIGINS, TX90_AXES, q):
        T = T @ _hom(p=o) @ _hom(_rot(ax, qi))
    return T


def _pose_matrix(pose):
    return _hom(quat_to_matrices(pose[None, 3:])[0], pose[:3])


@pytest.fixture(scope="module")
def sims():
    made = {cls.plugin_name: PyBulletBackend().create(cls(model_error=0.0), seed=0) for cls in ROBOTS}
    yield made
    for s in made.values():
        s.close()


@pytest.mark.parametrize("cls", ROBOTS, ids=lambda c: c.plugin_name)
def test_conformance(cls):
    check_robot(cls, PyBulletBackend())


@pytest.mark.parametrize("name", ["ur5e", "ur10e", "tx90"])
def test_fk_matches_published_kinematics(sims, name):
    sim = sims[name]
    rng = np.random.default_rng(7)
    for _ in range(5):
        q = rng.uniform(-math.pi, math.pi, 6)
        T = dh_flange(DH[name], q) if name != "tx90" else tx90_flange(q)
        F = _pose_matrix(sim.fk(q, "flange"))
        assert np.abs(F[:3, 3] - T[:3, 3]).max() < 1e-6
        assert np.abs(F[:3, :3] - T[:3, :3]).max() < 1e-6
        E = _pose_matrix(sim.fk(q))  # the TCP: along the flange's z, same axes
        offset = 0.15 if name != "tx90" else 0.0
        assert np.abs(E[:3, 3] - (T[:3, 3] + offset * T[:3, 2])).max() < 1e-6
        assert np.abs(E[:3, :3] - T[:3, :3]).max() < 1e-6


@pytest.mark.parametrize("name", ["ur5e", "ur10e", "tx90"])
def test_link_masses_match_published(sims, name):
    sim = sims[name]
    c = sim._c
    arm = [sim._links[ln] for ln in _arm_link_names(name)]
    masses = [c.getDynamicsInfo(sim.body, j)[0] for j in arm]
    assert np.allclose(masses, MASSES[name], atol=1e-9)
    if name == "tx90":
        # pybullet zeroes a fixed base's mass: read the URDF
        base = ET.parse(urdf_writer.model_path("tx90")).getroot().find("./link[@name='base_link']/inertial/mass")
        assert float(base.get("value")) == pytest.approx(10.733)
    else:  # the gripper: 0.9 kg (Robotiq 2F-85 datasheet)
        tool = [sim._links[n] for n in ("gripper_palm", "finger_left", "finger_right")]
        assert sum(c.getDynamicsInfo(sim.body, j)[0] for j in tool) == pytest.approx(0.9)


def _arm_link_names(name):
    if name == "tx90":
        return [f"link_{i}" for i in range(1, 7)]
    return [f"{j}_link" for j in urdf_writer.UR_JOINTS]


def test_ur_gravity_matches_published_centres_of_mass(sims):
    """g(q) = dV/dq with V from the published DH-frame centres of mass (UR's DH page /
    ROS 2 description) and the gripper's 0.8 kg palm and 2 x 0.05 kg fingers."""
    coms = [(0, -0.02561, 0.00193), (0.2125, 0, 0.11336), (0.15, 0, 0.0265),
            (0, -0.0018, 0.01634), (0, 0.0018, 0.01634), (0, 0, -0.001159)]
    dh, m = DH["ur5e"], MASSES["ur5e"]

    def V(q):
        T, v = np.eye(4), 0.0
        for (d, a, alpha), qi, mi, c in zip(dh, q, m, coms):
            T = T @ _hom(_rot("z", qi)) @ _hom(p=(0, 0, d)) @ _hom(p=(a, 0, 0)) @ _hom(_rot("x", alpha))
            v += mi * 9.81 * (T @ np.r_[c, 1.0])[2]
        v += 9.81 * (0.8 * (T @ [0, 0, 0.055, 1])[2] + 0.1 * (T @ [0, 0, 0.135, 1])[2])
        return v

    q = np.asarray(UR5e.home) + 0.3
    e = 1e-6
    g = np.array([(V(q + e * np.eye(6)[i]) - V(q - e * np.eye(6)[i])) / (2 * e) for i in range(6)])
    assert np.allclose(sims["ur5e"].bias_torques(q, 0 * q), g, atol=1e-5)


def test_ur_inertias_round_trip_through_the_urdf():
    """The principal-axes inertias written to the URDF, rotated back into DH frames, are
    the published tensors."""
    root = ET.parse(urdf_writer.model_path("ur10e")).getroot()
    spec = urdf_writer.UR_MODELS["ur10e"]
    for i, jname in enumerate(urdf_writer.UR_JOINTS):
        inert = root.find(f"./link[@name='{jname}_link']/inertial")
        r, p, y = map(float, inert.find("origin").get("rpy").split())
        R = _rot("z", y) @ _rot("y", p) @ _rot("x", r)
        el = inert.find("inertia")
        D = np.diag([float(el.get(k)) for k in ("ixx", "iyy", "izz")])
        I_link = R @ D @ R.T
        Ra = _rot("x", spec["dh"][i][2])  # DH frame i in link i's frame
        assert np.allclose(Ra.T @ I_link @ Ra, spec["inertias"][i], atol=1e-9)


def test_regenerated_urdfs_equal_the_committed_files():
    for stem, text in urdf_writer.generate().items():
        with open(urdf_writer.model_path(stem), encoding="utf-8") as fh:
            assert fh.read() == text, f"{stem}.urdf differs from the generator: run python -m plugins.robots.urdf_writer"
        assert "mesh" not in text


def test_gripper_opens_and_closes(sims):
    sim = sims["ur5e"]
    c = sim._c
    fingers = [sim._links[n] for n in ("finger_left", "finger_right")]
    for width in (0.06, 0.0, 0.085):
        sim.set_gripper(width)
        q, dq = sim.state()
        for _ in range(20):
            sim.step(sim.bias_torques(q, 0 * q))
        opening = [c.getJointState(sim.body, j)[0] for j in fingers]
        assert np.allclose(opening, width / 2, atol=1e-3)
    sim.reset(np.asarray(UR5e.home))


# -- sensor signals from a short simulated standstill with a known external force -----------
def _record(robot, force=(0.0, 0.0, 20.0), n_cal=100, n_rec=150, seed=0):
    """Hold home with joint PD + model gravity; from the end of the calibration on, the
    environment pushes on the TCP with ``force`` (B axes). Emulates the backend's F/T hook:
    the reaction of ``robot.ft_joint`` (what the arm exerts on the tool, flange axes,
    about the flange origin) turned into B axes."""
    sim = PyBulletBackend().create(robot, seed=seed)
    c = sim._c
    ft_link = sim._links["flange"] if robot.ft_joint else None
    if ft_link is not None:
        c.enableJointForceTorqueSensor(sim.body, ft_link, True)
    n = n_cal + n_rec
    Q, DQ, TAU, POSE, JAC, FT = (np.empty((n, 6)), np.empty((n, 6)), np.empty((n, 6)), np.empty((n, 7)),
                                 np.empty((n, 6, 6)), np.empty((n, 6)))
    q_home = np.asarray(robot.home)
    try:
        for k in range(n):
            q, dq, pose, J, b = sim.control_inputs()
            tau = b + sim.model.mass_matrix(q) @ (400.0 * (q_home - q) - 40.0 * dq)
            Q[k], DQ[k], TAU[k], POSE[k], JAC[k] = q, dq, tau, pose, J
            if k >= n_cal:
                sim.apply_external_force(force, pose[:3])
            sim.step(tau)
            if ft_link is not None:  # measured during that step; belongs to sample k
                R = quat_to_matrices(sim.pose("flange")[None, 3:])[0]
                w = np.asarray(c.getJointState(sim.body, ft_link)[2])
                FT[k] = np.r_[R @ w[:3], R @ w[3:]]
        rec = Recording(dt=sim.timestep, q=Q, dq=DQ, tau_cmd=TAU, pose=POSE, jacobian=JAC,
                        calibration=slice(0, n_cal), record=slice(n_cal, n),
                        ft=FT if ft_link is not None else None)
        return rec, robot.signals(rec, sim.model, np.random.default_rng(seed))
    finally:
        sim.close()


def test_ur5e_signals_from_its_flange_sensor():
    rec, sig = _record(UR5e())
    assert set(sig) == {"q", "dq", "pose_B_E", "ft_E", "wrench_B"}
    assert all(v.shape[0] == 150 for v in sig.values())
    F = sig["wrench_B"][50:, :3].mean(axis=0)  # environment pushes up: +F_z in B
    assert abs(F[2] - 20.0) < 1.0 and np.abs(F[:2]).max() < 1.0
    # raw sensor: tool weight (0.9 kg) along the flange's z (pointing down) plus the push
    assert sig["ft_E"][:, 2].mean() == pytest.approx(0.9 * 9.81 - 20.0, abs=5.0)  # bias std 2 N
    with pytest.raises(UnsupportedError, match="flange_joint"):
        UR5e().signals(Recording(**{**rec.__dict__, "ft": None}), None, np.random.default_rng(0))


def test_ur10e_estimates_wrench_from_currents_noisier_than_ur5e():
    rec, sig = _record(UR10e())
    assert {"current", "tau_ext", "wrench_B"} <= set(sig) and "ft_E" not in sig
    assert sig["current"].shape == (150, 6)
    F = sig["wrench_B"][75:, :3].mean(axis=0)
    assert abs(F[2] - 20.0) < 4.0
    _, still10 = _record(UR10e(), force=(0, 0, 0))
    _, still5 = _record(UR5e(), force=(0, 0, 0))
    assert still10["wrench_B"][:, :3].std() > still5["wrench_B"][:, :3].std()


def test_tx90_streams_at_25_hz_without_wrench():
    robot = TX90()
    rec, sig = _record(robot, force=(0, 0, 0), n_cal=50, n_rec=1000)  # 1 s at the 1 kHz control rate
    t = sig.pop("__t__")
    assert set(sig) == {"q", "dq", "tau", "pose_B_E", "twist_B"}
    assert len(t) == 25 and np.allclose(np.diff(t), 1 / 25) and t[0] == 0.0
    assert all(v.shape[0] == 25 for v in sig.values())
    assert np.array_equal(sig["q"], rec.q[50::40])


def test_tx90_peg_is_refused_naming_the_gripper():
    from plugins.tasks.peg import PegTask

    with pytest.raises(UnsupportedError, match="gripper"):
        TX90().require("gripper", by="peg")
    with pytest.raises(UnsupportedError, match="gripper"):
        PegTask().run(TX90(), PyBulletBackend(), "success", 0)


@pytest.mark.parametrize("cls", ROBOTS, ids=lambda c: c.plugin_name)
def test_yaml_lists_every_parameter_with_its_default(cls):
    import yaml
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "conf" / "robot" / f"{cls.plugin_name}.yaml"
    text = path.read_text()
    node = yaml.safe_load(text)
    assert node.pop("_target_") == f"{cls.__module__}.{cls.__qualname__}"
    assert node == cls.default_params()
    assert all("#" in line for line in text.splitlines()[1:] if line.strip())


@pytest.mark.parametrize("cls,kw", [
    (UR5e, {"force_noise_std": -1.0}), (UR5e, {"model_error": 0.9}), (UR10e, {"estimate_cutoff": 0.0}),
    (UR10e, {"current_noise_std": float("nan")}), (TX90, {"stream_rate": 0.0}), (TX90, {"stream_rate": 30.0}),
    (TX90, {"cart_stiffness_trans": -5.0}),
])
def test_invalid_params_rejected(cls, kw):
    with pytest.raises(ConfigError, match=list(kw)[0]):
        cls(**kw).validate()


def test_tx90_motor_torque_carries_the_drive_friction():
    """tau = tau_cmd + Fc tanh(dq / v_s) + Fv dq + noise: with the noise off, the reported
    torque minus the commanded one is the friction model, opposing motion, zero at rest."""
    robot = TX90(torque_noise_rel=0.0)
    rec, sig = _record(robot, force=(0, 0, 0), n_cal=50, n_rec=250)
    rated = np.array(robot.tau_max)
    dq = np.array([[0.0] * 6, [0.5] * 6, [-0.5] * 6, [0.001] * 6])
    F = robot.friction_torque(dq)
    assert np.allclose(F[0], 0) and np.all(F[1] > 0) and np.allclose(F[2], -F[1])
    assert np.allclose(F[1], robot.coulomb_friction_rel * rated * np.tanh(0.5 / robot.friction_speed)
                       + robot.viscous_friction_rel * rated * 0.5)
    assert np.all(np.abs(F[3]) < 0.1 * robot.coulomb_friction_rel * rated)  # smoothed through zero speed
    idx = np.arange(len(rec.q))[rec.record][::robot.stream_step]
    assert np.allclose(sig["tau"], rec.tau_cmd[idx] + robot.friction_torque(rec.dq[idx]), rtol=0, atol=1e-12)
    off = TX90(torque_noise_rel=0.0, coulomb_friction_rel=0.0, viscous_friction_rel=0.0)
    assert np.allclose(off.signals(rec, None, np.random.default_rng(0))["tau"], rec.tau_cmd[idx])
