"""The interfaces of the framework (docs/architecture.md): Robot, Backend (and its Sim),
Task, Dataset, Feature, Detector, Monitor and Protocol. Each plugin kind subclasses one of
these; the registry finds them through entry points (see framework/registry.py).

Conventions: SI units; quaternions are (x, y, z, w), scalar last, as in scipy and
pybullet; a pose is position (3) followed by a quaternion (4).
"""
from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any, ClassVar, Sequence

import numpy as np

from framework.errors import ConfigError, InvalidInput, UnsupportedError
from framework.geometry import MOUNTINGS, matrix_to_quat
from framework.params import Plugin
from framework.scene import IDENTITY_POSE, Box, ConvexHull, Cylinder, MechLink
from framework.trial import Trial


# ---------------------------------------------------------------------------------------
# Robots and backends
# ---------------------------------------------------------------------------------------
@dataclass
class Recording:
    """What a simulated run recorded every control cycle, before any sensor model:
    the true joint state, the commanded torques, the end-effector pose, the *model*
    Jacobian at the end effector and, where the robot has a force/torque sensor, the
    wrench the engine transmits through it. ``calibration`` indexes the unloaded
    standstill before the skill, ``record`` the samples the trial keeps."""

    dt: float
    q: np.ndarray  # (N, dof) rad
    dq: np.ndarray  # (N, dof) rad/s
    tau_cmd: np.ndarray  # (N, dof) N m, applied by the actuators
    pose: np.ndarray  # (N, 7) end effector in B, quaternion with w >= 0 (either sign is the same rotation)
    jacobian: np.ndarray  # (N, 6, dof) model Jacobian at the end effector, B axes
    calibration: slice
    record: slice
    ft: np.ndarray | None = None  # (N, 6) engine wrench at the sensor, on the tool, B axes
    #: further per-cycle engine data a sensor model needs, e.g. {"contacts": {link: [(points, forces), ...]}}
    extra: dict = field(default_factory=dict)


class Robot(Plugin, ABC):
    """A robot model and its sensors. Concrete robots state where their model comes
    from, their control rate and the noise, bias and rate of each sensor (with sources).

    ``capabilities`` lists what tasks can ask for: ``"gripper"``, ``"joint_torque"``,
    ``"flange_ft"``, ``"tactile"``, ...

    The description backends load (class attributes): ``urdf_path()``, ``arm_joints``,
    ``finger_joints`` (empty without a gripper), ``frames`` (name -> link; ``"ee"`` is the
    tool centre point, ``"flange"`` the tool flange), ``ee_frame``, ``contact_links``
    (links that may touch the scene), ``home`` (rad), ``tau_max`` (N m), ``finger_max``
    (m per finger), ``grasp_force`` (N), ``ft_joint`` (joint whose transmitted wrench a
    force/torque sensor measures, or None) and ``work_point`` (a point in B in front of
    the robot that the tool reaches pointing down; tasks place their scene there). The
    robot's root link is the base frame B and stands at the world origin.

    ``signals(recording, model, rng)`` turns a Recording into the signals the real
    robot's sensors give (``q``, ``dq``, ``pose_B_E``, ``wrench_B`` and the robot's own,
    such as ``tau``, ``tau_ext`` or ``ft_E``), with noise, bias and estimation.
    """

    dof: ClassVar[int]
    control_rate: ClassVar[float]  # Hz
    capabilities: ClassVar[tuple[str, ...]] = ()
    #: the signals ``signals()`` returns (checked against features before simulating)
    provides: ClassVar[tuple[str, ...]] = ()
    finger_joints: ClassVar[tuple[str, ...]] = ()
    ft_joint: ClassVar[str | None] = None
    ee_frame: ClassVar[str] = "ee"
    #: where the robot stands (a parameter of the robots that list ``mounted``)
    mounting: str = "table"
    #: mounting -> (point in B (m) where W's work point lies, home of that mounting (rad))
    mounted: ClassVar[dict[str, tuple[tuple[float, ...], tuple[float, ...]]]] = {}

    def _mount(self) -> None:
        """In ``__init__`` of a robot with ``mounted``: the home of its mounting."""
        if self.mounting in self.mounted:
            self.home = tuple(self.mounted[self.mounting][1])

    def _validate_extra(self) -> None:
        """A mounting the robot does not list is refused (``base_pose``)."""
        self.base_pose()

    def base_pose(self) -> np.ndarray:
        """The pose (7,) of B in the world W: position (m) and quaternion (x, y, z, w)."""
        if self.mounting == "table":
            return np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
        if self.mounting not in self.mounted:
            raise UnsupportedError(f"robot {self.plugin_name!r} cannot be mounted on a {self.mounting!r} "
                                   f"(it can: table{''.join(', ' + m for m in self.mounted)})")
        R_WB = MOUNTINGS[self.mounting]
        p_WB = np.asarray(self.work_point, float) - R_WB @ np.asarray(self.mounted[self.mounting][0], float)
        return np.concatenate((p_WB, matrix_to_quat(R_WB)))

    def urdf_path(self) -> str:
        raise NotImplementedError(f"{type(self).__name__} gives no URDF")

    def package_dirs(self) -> dict[str, str]:
        """package:// names used by the URDF -> folders (for engines that resolve them)."""
        return {}

    @abstractmethod
    def signals(self, rec: Recording, model, rng: np.random.Generator) -> dict[str, np.ndarray]:
        ...

    def require(self, *needs: str, by: str) -> None:
        missing = [n for n in needs if n not in self.capabilities]
        if missing:
            raise UnsupportedError(
                f"robot {self.plugin_name or type(self).__name__!r} cannot do {by}: it lacks "
                f"{', '.join(missing)} (it has: {', '.join(self.capabilities) or 'nothing'})"
            )


class Backend(Plugin, ABC):
    """A physics engine. ``create(robot, ...)`` returns a Sim holding the robot; the Sim
    answers kinematic and dynamic queries and steps the simulation with contact."""

    @abstractmethod
    def create(self, robot: Robot, *, seed: int = 0) -> "Sim":
        ...


class Dynamics(ABC):
    """Kinematic and dynamic queries of one robot that leave every simulated state as it
    is: arm joints only (``robot.arm_joints``; the fingers sit at their commanded
    opening with zero velocity), base frame B, SI units. ``frame`` is a name of
    ``robot.frames`` or a link name; None is the end effector (``robot.ee_frame``)."""

    @abstractmethod
    def fk(self, q: np.ndarray, frame: str | None = None) -> np.ndarray:
        """Pose (7,) of ``frame`` in B at the joint positions ``q`` (dof,) rad."""

    @abstractmethod
    def jacobian(self, q: np.ndarray, frame: str | None = None) -> np.ndarray:
        """(6, dof) geometric Jacobian of ``frame``'s origin at ``q``: linear rows (m/rad)
        first, then angular rows (rad/rad), B axes."""

    @abstractmethod
    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """(dof, dof) joint-space inertia M(q), kg m^2 (symmetric positive definite)."""

    @abstractmethod
    def bias_torques(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Coriolis, centrifugal and gravity torques C(q, dq) dq + g(q), N m: the torques
        that hold the arm at (q, dq) without acceleration."""

    @abstractmethod
    def inverse_dynamics(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> np.ndarray:
        """Joint torques (dof,) N m that give the accelerations ``ddq`` (rad/s^2) at
        (q, dq): M(q) ddq + C(q, dq) dq + g(q)."""

    def inverse_dynamics_batch(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> np.ndarray:
        """``inverse_dynamics`` of each row of q, dq, ddq (N, dof) -> (N, dof) N m. This
        default asks row by row; a compiled model answers it in one call."""
        return np.array([self.inverse_dynamics(a, b, c) for a, b, c in zip(q, dq, ddq)]).reshape(np.shape(q))


class Mechanism(ABC):
    """An articulated scene body made by ``Sim.add_mechanism``: a fixed base and rigid
    links (``framework.scene.MechLink``) on revolute or prismatic joints. Joint ``i`` is
    link ``i``'s joint to its parent; positions are rad or m, velocities rad/s or m/s,
    efforts N m or N. Links of one mechanism never collide with each other."""

    @abstractmethod
    def reset(self, positions: Sequence[float]) -> None:
        """Set the joint positions (no physics step), velocities zero."""

    @abstractmethod
    def states(self) -> tuple[np.ndarray, np.ndarray]:
        """(positions (n,), velocities (n,)) of the joints now."""

    @abstractmethod
    def apply(self, forces: Sequence[float]) -> None:
        """Joint efforts (n,) acting during the next control cycle only: a task that
        models springs and dampers calls it every cycle."""

    @abstractmethod
    def hold(self, i: int, max_effort: float) -> None:
        """Hold joint ``i`` still against efforts up to ``max_effort`` (N m or N) until
        called again (the efforts of ``apply`` still act); 0 releases it. Each engine
        states how far a held joint may creep."""

    @abstractmethod
    def link_pose(self, i: int) -> np.ndarray:
        """Pose (7,) of link ``i``'s frame in B now."""

    @abstractmethod
    def in_contact(self, other: Any, link: int | None = None) -> bool:
        """Whether link ``link`` (any link if None) touches the scene body ``other``, as
        of the last step."""


class Sim(Dynamics):
    """One simulated world with one robot in it, made by ``Backend.create``.

    Frames and units: the robot's root link is the base frame B and stands at the world
    origin, so every pose is in B unless said otherwise: position (3, m) then quaternion
    (x, y, z, w). Joint-space quantities cover the arm joints only. The ``Dynamics``
    queries of the Sim answer for the *true* simulated robot (alone, without scene
    bodies); ``model`` answers them for the robot model that estimation and control use
    (link masses and inertias perturbed by ``robot.model_error``; ``model.mass_scale``
    holds the factor of each link). ``timestep`` is one control cycle (s), ``time`` the
    simulated time (s).

    Scene bodies: the ``add_*`` methods return an opaque body handle that the other
    scene methods take. Friction coefficients are Coulomb coefficients; each engine
    states how it combines those of two touching bodies (the tasks give tools 1.0, so
    the pair gets the other body's coefficient on every engine).

    Methods whose default here raises UnsupportedError are optional: an engine that
    lacks one leaves that default, whose message names the Sim, the method and the
    engine's reason (``unsupported``); ``supports(name)`` says whether the Sim provides
    a method. ``framework.testing.check_backend`` exercises the whole contract.
    """

    timestep: float
    time: float
    robot: Robot
    model: Dynamics
    #: optional method -> why this engine lacks it (quoted by the UnsupportedError)
    unsupported: ClassVar[dict[str, str]] = {}

    def _unsupported(self, method: str):
        why = self.unsupported.get(method, "the engine does not provide it")
        raise UnsupportedError(f"{type(self).__name__} does not support {method}: {why}")

    def supports(self, method: str) -> bool:
        """Whether this Sim provides the optional method ``method`` (every abstract one
        it provides by definition)."""
        base = getattr(Sim, method, None)
        if not callable(base) or method.startswith("_"):
            raise ValueError(f"{method!r} is not a method of the Sim contract; allowed: "
                             f"{', '.join(n for n in dir(Sim) if not n.startswith('_') and callable(getattr(Sim, n)))}")
        return getattr(type(self), method) is not base

    # -- the robot: state, stepping, sensing --------------------------------------------
    @abstractmethod
    def reset(self, q: np.ndarray, dq: np.ndarray | None = None) -> None:
        """Set the arm state: positions ``q`` (rad), velocities ``dq`` (rad/s, default
        zero); no physics step."""

    @abstractmethod
    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """(q rad, dq rad/s) of the arm joints now."""

    @abstractmethod
    def step(self, tau: np.ndarray) -> None:
        """Apply the arm joint torques ``tau`` (dof,) N m for one control cycle
        (``timestep``, however many physics steps the engine takes) and advance."""

    @abstractmethod
    def control_inputs(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """What a torque controller reads each cycle, in one call: (q rad, dq rad/s,
        simulated end-effector pose (7,) in B with the quaternion's w >= 0, *model*
        Jacobian (6, dof) at the end effector, *model* bias torques C dq + g in N m)."""

    def control_state(self) -> tuple:
        """Optional hook of the compiled control cycle (framework.control.rollout): (q
        rad, dq rad/s, chain, pose) with q, dq (dof,) float64 contiguous arrays of the
        arm state now (they may be views of the engine's state, read before the next
        ``step``), ``chain`` the model's ``framework.control.chain.ChainModel`` (J and
        bias at (q, dq)) and ``pose`` None (E's pose is the chain's forward kinematics,
        the model's kinematics being the robot's) or the engine's (position (3,) m,
        scalar-first quaternion (w, x, y, z)) float64 arrays, e.g. views of its state:
        what ``control_inputs`` returns, the quaternion with w >= 0. A Sim without it
        runs ``control_inputs``."""
        self._unsupported("control_state")

    @abstractmethod
    def pose(self, frame: str | None = None) -> np.ndarray:
        """Pose (7,) of robot ``frame`` (default the end effector) in B, from the
        simulated state."""

    @abstractmethod
    def set_gripper(self, width: float, force: float | None = None) -> None:
        """Command the finger opening ``width`` (m, both fingers together, clipped to
        [0, 2 robot.finger_max]) with at most ``force`` (N per finger, default
        ``robot.grasp_force``). Does nothing on a robot without fingers."""

    @abstractmethod
    def arm_joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) position limits (dof,) of the arm joints, rad, from the model
        the engine loaded; -inf/+inf for continuous joints."""

    def ft_wrench(self) -> np.ndarray:
        """Wrench (6,) the arm exerts on the tool through the robot's ``ft_joint``: force
        (N) then moment (N m) about the joint's origin, B axes. UnsupportedError for a
        robot without ``ft_joint``; each engine states at which step it is taken."""
        self._unsupported("ft_wrench")

    def contacts_on(self, frame: str) -> tuple[np.ndarray, np.ndarray]:
        """Contacts on robot link ``frame`` after the last step, for tactile models:
        (points (K, 3) m in the link's frame, normal forces (K,) N)."""
        self._unsupported("contacts_on")

    def apply_external_force(self, force, point=None, frame: str | None = None) -> None:
        """A force ``force`` (3, N, B axes) on robot link ``frame`` (default the end
        effector) at ``point`` (3, m in B; default the frame's origin), during the next
        control cycle only: a disturbance from the environment."""
        self._unsupported("apply_external_force")

    def raise_solver_iterations(self, n: int) -> int | None:
        """Run at least ``n`` contact-solver iterations per physics step from now on
        (never fewer than the backend is set to) and return the count in effect. An
        engine whose solver has no iteration count (it iterates to convergence) ignores
        it and returns None."""
        return None

    # -- scene bodies ------------------------------------------------------------------
    @abstractmethod
    def add_body(self, shapes: Sequence, pose=IDENTITY_POSE, *, mass: float = 0.0, friction: float = 0.5,
                 contact_stiffness: float | None = None, contact_damping: float | None = None,
                 restitution: float = 0.0, rgba=(0.6, 0.6, 0.65, 1.0)) -> Any:
        """A rigid body of primitive ``shapes`` (framework.scene Box/Cylinder, poses in
        the body frame) with its frame at ``pose`` (B); a single shape's own pose moves
        the body frame onto the shape. ``mass`` (kg) 0 makes it static. ``friction`` is
        its Coulomb coefficient; ``contact_stiffness`` (N/m) and ``contact_damping``
        (N s/m) make its contacts compliant; ``restitution`` (1) its bounce; ``rgba``
        its colour where the engine renders. Returns a body handle."""

    def add_box(self, half_extents, pose=IDENTITY_POSE, **kw) -> Any:
        """``add_body`` of one box of ``half_extents`` (3, m) at ``pose``."""
        return self.add_body([Box(tuple(half_extents))], pose, **kw)

    def add_cylinder(self, radius: float, length: float, pose=IDENTITY_POSE, **kw) -> Any:
        """``add_body`` of one cylinder (m), axis along z of ``pose``."""
        return self.add_body([Cylinder(radius, length)], pose, **kw)

    @abstractmethod
    def body_pose(self, body: Any) -> np.ndarray:
        """Pose (7,) of the frame of scene ``body`` in B now."""

    @abstractmethod
    def set_friction(self, body: Any, friction: float) -> None:
        """Set the Coulomb coefficient of ``body``'s surfaces from now on."""

    @abstractmethod
    def in_contact(self, a: Any, b: Any = None) -> bool:
        """Whether scene body ``a`` touches ``b`` (any body, the robot included, if
        None) as of the last step: some pair of their surfaces is at distance <= 0."""

    @abstractmethod
    def contact_force(self, a: Any, b: Any = None) -> float:
        """Sum of the normal contact forces (N) between ``a`` and ``b`` (any body if
        None); each engine states at which step it is taken."""

    @abstractmethod
    def attach_to_ee(self, body: Any, pose_E_body=None, frame: str | None = None) -> Any:
        """The grasp: fix ``body`` rigidly to robot ``frame`` (default the end effector)
        at ``pose_E_body`` (7, the body frame in ``frame``; default where it is now) and
        stop it colliding with the robot. Returns a grasp handle for ``release``."""

    def release(self, grasp: Any) -> None:
        """Open the grasp ``grasp`` (a handle of ``attach_to_ee``): the body is free
        from now on (it still does not collide with the robot)."""
        self._unsupported("release")

    @abstractmethod
    def ignore_robot_collisions(self, body: Any) -> None:
        """No collisions between any part of scene ``body`` and the robot from now on
        (a held body made of several engine parts, see ``add_rigid_body``)."""

    def add_rigid_body(self, hull: ConvexHull, shapes: Sequence = (), *, mass: float, inertia: float,
                       friction: float) -> Any:
        """A dynamic rigid body at the origin of B: the convex ``hull`` (its frame is the
        body's) plus primitive ``shapes`` (Box/Cylinder/Capsule, body frame) fixed to
        it, ``mass`` kg, isotropic rotational inertia ``inertia`` (kg m^2) about its
        origin. Returns a body handle."""
        self._unsupported("add_rigid_body")

    # -- articulated scene bodies --------------------------------------------------------
    def add_hinged_body(self, shapes: Sequence, hinge_pose, *, mass: float, com, inertia_diag,
                        friction: float = 0.5, hinge_friction: float = 0.0, lower: float = 0.0,
                        upper: float = 3.0, rgba=(0.75, 0.75, 0.7, 1.0)) -> Any:
        """A rigid body of primitive ``shapes`` (poses in the hinge frame) turning about
        z of ``hinge_pose`` (B; the angle is 0 there): ``mass`` kg with its centre
        ``com`` (3, m, hinge frame) and principal inertia ``inertia_diag`` (3, kg m^2,
        hinge-frame axes, about the centre of mass); ``friction`` the Coulomb coefficient
        of its surfaces, ``hinge_friction`` the hinge's Coulomb torque (N m),
        ``lower``/``upper`` its limits (rad). Returns a body handle."""
        self._unsupported("add_hinged_body")

    def hinge_state(self, body: Any) -> tuple[float, float]:
        """(angle rad, angular velocity rad/s) of a hinged body about its hinge's +z."""
        self._unsupported("hinge_state")

    def set_hinge_state(self, body: Any, angle: float, rate: float = 0.0) -> None:
        """Set a hinged body's angle (rad) and angular velocity (rad/s); no physics step."""
        self._unsupported("set_hinge_state")

    def apply_hinge_torque(self, body: Any, torque: float) -> None:
        """Torque (N m, about the hinge's +z) on a hinged body during the next control
        cycle only."""
        self._unsupported("apply_hinge_torque")

    def add_mechanism(self, base_pose, links: Sequence[MechLink]) -> Mechanism:
        """A mechanism: a fixed base at ``base_pose`` (B) with the rigid ``links``
        (framework.scene.MechLink). Returns its Mechanism handle."""
        self._unsupported("add_mechanism")

    def add_screw(self, shapes: Sequence, pose=IDENTITY_POSE, *, pitch: float, mass: float,
                  damping: float = 0.0, friction: float = 0.5) -> Any:
        """A body on an ideal thread fixed in the scene along z of ``pose`` (B): it
        advances ``pitch`` (m per revolution, negative: left-handed) along +z per
        positive revolution about z; ``damping`` is the thread's viscous friction,
        N m s/rad. Returns a body handle."""
        self._unsupported("add_screw")

    def screw_state(self, body: Any) -> tuple[float, float]:
        """(angle rad, angular velocity rad/s) of a screw body about its axis."""
        self._unsupported("screw_state")

    def set_screw_state(self, body: Any, angle: float, rate: float = 0.0) -> None:
        """Set a screw body's angle (rad) and angular velocity (rad/s); the translation
        follows from the pitch."""
        self._unsupported("set_screw_state")

    def close(self) -> None:
        """Free the engine's resources; the Sim is unusable afterwards."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


# ---------------------------------------------------------------------------------------
# Tasks and datasets
# ---------------------------------------------------------------------------------------
class Task(Plugin, ABC):
    """Scene, skill and outcomes. ``run`` builds the scene on a backend, runs the skill
    under a controller and returns the Trial of the requested outcome. Contact comes from
    the physics engine or a physically modelled mechanism, never from a scripted trace.

    Docstrings of concrete tasks have the sections Skill, Outcomes, Signals, Source.
    """

    outcomes: ClassVar[tuple[str, ...]]
    signals: ClassVar[tuple[str, ...]]
    #: robot plugin names supported; empty: any robot that has every capability in `needs`
    robots: ClassVar[tuple[str, ...]] = ()
    needs: ClassVar[tuple[str, ...]] = ()
    backends: ClassVar[tuple[str, ...]]
    #: signals the task adds to the robot's own (e.g. the wrench in the skill frame)
    adds: ClassVar[tuple[str, ...]] = ()

    def provided_signals(self, robot: Robot) -> set[str]:
        """The signals a trial of this task on ``robot`` will have (empty: unknown)."""
        return set(robot.provides) | set(self.adds) if robot.provides else set()

    def check_supported(self, robot: Robot, backend: Backend) -> None:
        """Raise UnsupportedError, naming what is missing, before any simulation."""
        name = self.plugin_name or type(self).__name__
        robot.require(*self.needs, by=f"task {name!r}")
        if self.robots and robot.plugin_name not in self.robots:
            raise UnsupportedError(
                f"task {name!r} does not support robot {robot.plugin_name!r}; "
                f"supported: {', '.join(self.robots)}"
            )
        if backend.plugin_name not in self.backends:
            raise UnsupportedError(
                f"task {name!r} does not support backend {backend.plugin_name!r}; "
                f"supported: {', '.join(self.backends)}"
            )

    def check_run(self, robot: Robot, backend: Backend, outcome: str) -> None:
        """Everything ``run`` checks before simulating: the combination, the outcome and
        every plugin's parameters."""
        self.check_supported(robot, backend)
        self.check_outcome(outcome)
        self.validate()
        robot.validate()
        backend.validate()

    def check_outcome(self, outcome: str) -> None:
        if outcome not in self.outcomes:
            raise ConfigError(
                f"task {self.plugin_name!r} has no outcome {outcome!r}; allowed: {', '.join(self.outcomes)}"
            )

    @abstractmethod
    def run(self, robot: Robot, backend: Backend, outcome: str, seed: int) -> Trial:
        ...


class Dataset(Plugin, ABC):
    """Trials read from files instead of simulated."""

    @abstractmethod
    def load(self) -> list[Trial]:
        ...


# ---------------------------------------------------------------------------------------
# Features
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class FeatureSeq:
    """A feature sequence aligned with time: ``values`` (N, f) at times ``t`` (N,).

    ``quaternions`` lists the first column of each 4-column (x, y, z, w) quaternion
    block, so detectors can treat orientation on the rotation group. ``sample_labels``
    (N,) integers, where the trial had them (``Trial.sample_labels``), give each row's
    class (an index of ``meta['classes']``): what a SampleClassifier is fitted on.
    """

    t: np.ndarray
    values: np.ndarray
    columns: tuple[str, ...]
    quaternions: tuple[int, ...] = ()
    label: str | None = None
    onset: float | None = None
    meta: dict = field(default_factory=dict)
    sample_labels: np.ndarray | None = None

    def __post_init__(self):
        if self.values.ndim != 2 or self.values.shape != (self.t.shape[0], len(self.columns)):
            raise ValueError(
                f"FeatureSeq values must be (N={self.t.shape[0]}, f={len(self.columns)}), got {self.values.shape}"
            )
        if self.sample_labels is not None and np.shape(self.sample_labels) != self.t.shape:
            raise ValueError(f"FeatureSeq sample_labels must be (N={self.t.shape[0]},), "
                             f"got {np.shape(self.sample_labels)}")

    def __len__(self):
        return int(self.t.shape[0])


@dataclass(frozen=True)
class FeatureVec:
    """One feature vector per trial."""

    values: np.ndarray
    columns: tuple[str, ...]
    label: str | None = None
    meta: dict = field(default_factory=dict)


@dataclass(frozen=True)
class FeatureGives:
    """What a feature's ``transform`` gives, declared before any trial is seen
    (``Feature.gives()``; checked against a detector's needs by framework.compat):
    ``form`` ``sequence`` (a FeatureSeq, one row per sample) or ``vector`` (one
    FeatureVec per trial); ``quaternions`` (the rows hold declared quaternion blocks);
    ``sample_labels`` (the sequences carry the trial's per-sample labels where the trial
    has them); ``contents`` (named kinds of data a detector may need, e.g.
    ``door_haptics``: tangential force over the opening angle); ``columns`` (the column
    names where they are known before the data, else None)."""

    form: str = "sequence"
    quaternions: bool = False
    sample_labels: bool = False
    contents: frozenset[str] = frozenset()
    columns: tuple[str, ...] | None = None

    def __post_init__(self):
        if self.form not in FORMS:
            raise ValueError(f"FeatureGives form {self.form!r}; allowed: {', '.join(FORMS)}")
        object.__setattr__(self, "contents", frozenset(self.contents))


#: the forms of a feature's output: name -> how messages describe it
FORMS = {"sequence": "sequences (FeatureSeq, one row per sample)", "vector": "one vector per trial (FeatureVec)"}


class Feature(Plugin, ABC):
    """``transform(trial)`` gives a FeatureSeq (aligned with time) or a FeatureVec.
    ``requires`` names the trial signals it reads; a trial without them is refused with
    a message naming what is needed and what the trial has. ``gives()`` declares what
    the output provides (FeatureGives; it may depend on the parameters), so a protocol
    refuses a detector that cannot take it before simulating (framework.compat)."""

    requires: ClassVar[tuple[str, ...]] = ()

    def gives(self) -> FeatureGives:
        """What ``transform`` gives with these parameters (default: plain sequences)."""
        return FeatureGives()

    def fit(self, trials: Sequence[Trial]) -> "Feature":
        return self

    def check_trial(self, trial: Trial) -> None:
        missing = [s for s in self.requires if s not in trial.signals]
        if missing:
            raise ConfigError(
                f"feature {self.plugin_name!r} needs signals {', '.join(missing)}; "
                f"the trial has {', '.join(trial.signals) or 'none'}"
            )

    @abstractmethod
    def transform(self, trial: Trial) -> FeatureSeq | FeatureVec:
        ...


# ---------------------------------------------------------------------------------------
# Detectors and monitors
# ---------------------------------------------------------------------------------------
def persistent(exceed: np.ndarray, length: int) -> np.ndarray:
    """(N,) alarms: True at sample i when some channel of ``exceed`` (N, c) has been True
    on the ``length`` consecutive samples ending at i."""
    exceed = np.asarray(exceed, dtype=bool)
    if exceed.ndim == 1:
        exceed = exceed[:, None]
    n = exceed.shape[0]
    idx = np.arange(n)[:, None]
    last_false = np.maximum.accumulate(np.where(exceed, -1, idx), axis=0)
    run = idx - last_false
    return (run >= length).any(axis=1)


def check_finite(x: np.ndarray, what: str = "sample") -> None:
    if not np.all(np.isfinite(x)):
        bad = np.argwhere(~np.isfinite(np.atleast_1d(x)))
        raise InvalidInput(f"invalid input: {what} contains NaN or inf (at index {bad[0].tolist()})")


#: a streamed quaternion block whose norm differs from 1 by more than this is refused
QUATERNION_TOLERANCE = 1e-3


def check_sample(t: Any, x_t: Any, previous: float = -np.inf, columns: int | None = None,
                 quaternions: Sequence[int] = (), max_gap: float | None = None) -> tuple[float, np.ndarray]:
    """The one check of a streamed sample, used by every Monitor: ``(t, x)`` as a float
    and a float vector, or InvalidInput (one line naming the value) where the time stamp
    is not a number, not finite, not after ``previous`` (the last accepted one: time
    stamps increase strictly) or, with ``max_gap`` (s), more than ``max_gap`` after it;
    where the sample is not a vector of numbers (None, a string, a dict, a scalar), has
    not ``columns`` values, holds NaN or inf, or where a quaternion block (4 columns from
    each start in ``quaternions``, x y z w) is not of unit norm within
    QUATERNION_TOLERANCE (an all-zero block included). No limit on the rate: a recorded
    log at any rate passes; only ``max_gap``, where the caller sets it, bounds a jump."""
    if type(t) is not float:  # the common case first: a Python float (np.float64 is one)
        if isinstance(t, (bool, str, bytes)) or np.ndim(t) != 0:
            raise InvalidInput(f"invalid input: time stamp {t!r} is not a number")
        try:
            t = float(t)
        except (TypeError, ValueError):
            raise InvalidInput(f"invalid input: time stamp {t!r} is not a number") from None
    if not math.isfinite(t):
        raise InvalidInput(f"invalid input: time stamp t={t} is not finite")
    if t <= previous:
        how = "repeats" if t == previous else "goes back"
        raise InvalidInput(f"invalid input at t={t}: time stamp {how} (previous {previous}); time stamps must increase")
    if max_gap is not None and math.isfinite(previous) and t - previous > max_gap:
        raise InvalidInput(f"invalid input at t={t}: {t - previous:.6g} s after the previous sample at {previous}, "
                           f"more than max_gap={max_gap} s")
    if type(x_t) is np.ndarray and x_t.dtype == np.float64:
        x = x_t
    else:
        try:
            x = np.asarray(x_t)
        except ValueError:  # ragged nested lists
            raise InvalidInput(f"invalid input at t={t}: sample {_short(x_t)} is not a vector of numbers") from None
        if x.dtype.kind not in "biuf":
            raise InvalidInput(f"invalid input at t={t}: sample {_short(x_t)} is not a vector of numbers")
        x = x.astype(float, copy=False)
    if x.ndim != 1 or (columns is not None and x.shape[0] != columns):
        want = f"expected {columns} values" if columns is not None else "expected a vector"
        raise InvalidInput(f"invalid input at t={t}: {want}, got {_short(x_t)} of shape {x.shape}")
    v = x.tolist()  # Python floats: a few of them are checked faster than by numpy calls
    if not all(map(math.isfinite, v)):
        bad = next(i for i, e in enumerate(v) if not math.isfinite(e))
        raise InvalidInput(f"invalid input at t={t}: sample contains NaN or inf (value {v[bad]} at column {bad})")
    for q0 in quaternions:
        qx, qy, qz, qw = v[q0:q0 + 4]
        norm = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
        if abs(norm - 1.0) > QUATERNION_TOLERANCE:
            raise InvalidInput(f"invalid input at t={t}: quaternion at columns {q0}..{q0 + 3} {v[q0:q0 + 4]} has norm "
                               f"{norm:.6g}; a unit quaternion is expected (within {QUATERNION_TOLERANCE})")
    return t, x


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


class Detector(Plugin, ABC):
    """scikit-learn style anomaly detector.

    Subclasses store keyword hyper-parameters in ``__init__``; ``fit`` sets attributes
    ending in ``_`` and returns self; ``_score_rows(t, X)`` returns per-sample,
    per-channel scores (N, c), higher = more anomalous. The base class owns the alarm
    rule: a channel whose score exceeds ``threshold`` on ``persistence`` consecutive
    samples raises an alarm. ``monitor()`` streams the same rule sample by sample.
    """

    #: what the feature must give (checked by framework.compat before simulating):
    #: ``supervised`` needs the labels of failed training trials as well as successful ones;
    supervised: ClassVar[bool] = False
    #: the forms of FeatureGives it takes (``sequence``, ``vector``);
    accepts: ClassVar[tuple[str, ...]] = ("sequence",)
    #: whether it needs declared quaternion blocks; per-sample labels; named contents
    needs_quaternions: ClassVar[bool] = False
    needs_sample_labels: ClassVar[bool] = False
    needs_contents: ClassVar[tuple[str, ...]] = ()

    def refuses(self, gives: "FeatureGives") -> str | None:
        """Why these parameters cannot take what ``gives`` describes beyond the declared
        needs (e.g. a parameter that must agree with the feature's), or None."""
        return None

    def needs_meta(self) -> tuple[str, ...]:
        """Trial meta keys these parameters read (e.g. ``phases``): a protocol leaves out,
        naming them, the recorded trials that lack one."""
        return ()

    # -- to implement ---------------------------------------------------------------------
    @abstractmethod
    def fit(self, features: Sequence[FeatureSeq], labels: Sequence[str] | None = None) -> "Detector":
        ...

    @abstractmethod
    def _score_rows(self, t: np.ndarray, X: np.ndarray) -> np.ndarray:
        ...

    @property
    def threshold(self) -> float:
        return float(getattr(self, "threshold_", 0.0))

    @property
    def persistence(self) -> int:
        return 1

    # -- shared -------------------------------------------------------------------------
    def check_fitted(self) -> None:
        if not any(k.endswith("_") and not k.startswith("_") for k in vars(self)):
            raise ConfigError(f"detector {self.plugin_name or type(self).__name__!r} is not fitted yet")

    def score(self, x: FeatureSeq) -> np.ndarray:
        self.check_fitted()
        check_finite(x.values, "feature sequence")
        return self._score_rows(np.asarray(x.t, float), np.asarray(x.values, float))

    def alarm(self, x: FeatureSeq) -> np.ndarray:
        return persistent(self.score(x) > self.threshold, self.persistence)

    def monitor(self) -> "Monitor":
        self.check_fitted()
        return Monitor(self)

    def channel_names(self) -> list[str]:
        return list(getattr(self, "channels_", []))


class Monitor:
    """Online use of a fitted detector: ``update(t, x_t)`` once per sample returns True
    while an alarm is raised. Gives exactly the alarms of ``Detector.alarm`` on the
    same samples. Every sample passes ``check_sample`` first (``accept``): a time stamp
    that does not increase or is not finite, a sample that is not a vector of the
    fitted detector's ``columns_`` numbers, holds NaN or inf, or whose quaternion
    blocks (the detector's ``quaternion_columns_``) are not of unit norm raises
    InvalidInput (never a silent 'no alarm'); without ``columns_`` the first sample
    fixes the width. ``max_gap`` (s, default None: no limit)
    also refuses a time stamp more than that after the previous one (a stalled or
    reordered stream); set it on the monitor for a stream of known rate."""

    #: the most seconds between two samples (None: any; a log at any rate passes)
    max_gap: float | None = None

    def __init__(self, detector: Detector):
        self.detector = detector
        self._thr = detector.threshold
        self._len = detector.persistence
        cols = getattr(detector, "columns_", None)
        self.columns: int | None = None if cols is None else len(cols)
        self.quaternions: tuple[int, ...] = tuple(getattr(detector, "quaternion_columns_", ()))
        self.reset()

    def reset(self) -> None:
        """Start a new trial: no run of exceeding samples, no alarms, any time stamp next."""
        self._run = None
        self._last_t = -np.inf
        self.alarms: list[float] = []  # time stamps where an alarm was raised

    def accept(self, t: Any, x_t: Any) -> tuple[float, np.ndarray]:
        """``check_sample`` against this monitor's previous time stamp and the fitted
        layout; records ``t`` as the previous one. Every ``update`` calls it first."""
        t, x = check_sample(t, x_t, self._last_t, self.columns, self.quaternions, self.max_gap)
        self._last_t = t
        if self.columns is None:  # a detector without columns_: the first sample fixes the width
            self.columns = x.shape[0]
        return t, x

    def enter_phase(self, name: str, t: float) -> None:
        """The skill's program entered phase ``name`` at time ``t`` (s), as listed in a
        trial's ``meta['phases']``. Call it before the first sample at or after ``t``.
        Detectors that do not follow the skill's phases ignore it."""

    def score_sample(self, t: float, x: np.ndarray) -> np.ndarray:
        return self.detector._score_rows(np.array([t], float), x[None, :])[0]

    def update(self, t: float, x_t: Any) -> bool:
        t, x = self.accept(t, x_t)
        s = self.score_sample(t, x)
        exceed = s > self._thr
        if self._run is None:
            self._run = np.zeros(s.shape[0], dtype=np.int64)
        self._run = np.where(exceed, self._run + 1, 0)
        fire = bool((self._run >= self._len).any())
        if fire:
            self.alarms.append(float(t))
        return fire


class SampleClassifier(Detector):
    """A per-sample classifier: every row of a FeatureSeq gets a class, an index of
    ``classes_`` (class 0 the rest class: no event, e.g. "no force"). It is a Detector
    (same registry, config group ``detector``, conformance checks and streaming step):
    its one score channel is the probability that a sample is *not* of the rest class,
    and its alarm is "the decided class is not the rest class".

    Subclasses implement ``fit(features, labels=None)`` from the rows' ``sample_labels``
    (``labels``, the trials' outcomes, are ignored; ``training_rows`` gathers the rows
    and refuses sequences without labels), setting ``classes_``, and
    ``_proba_rows(t, X)`` (N, C) class probabilities; ``_decide_rows(t, X)`` (N,) the
    class of each row on its own (default: the most probable). ``vote`` (None or
    (length, needed)) is an optional filter on the decided classes: the output is the
    class that holds at least ``needed`` of the last ``length`` decisions, else the rest
    class. ``predict`` applies it in batch and the monitor's ``classify`` sample by
    sample, with the same result; each trial starts with an empty buffer.
    """

    supervised: ClassVar[bool] = True
    needs_sample_labels: ClassVar[bool] = True
    #: marks a per-sample classifier among the detectors (protocols and checks ask it)
    per_sample: ClassVar[bool] = True
    vote: tuple[int, int] | None = None

    @abstractmethod
    def _proba_rows(self, t: np.ndarray, X: np.ndarray) -> np.ndarray:
        ...

    def _decide_rows(self, t: np.ndarray, X: np.ndarray) -> np.ndarray:
        return np.argmax(self._proba_rows(t, X), axis=1)

    @staticmethod
    def training_rows(features: Sequence[FeatureSeq], who: str) -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
        """(X (N, f), y (N,) int, class names) of every row of ``features``; ConfigError
        where a sequence has no ``sample_labels`` or no ``meta['classes']``, or where the
        sequences disagree on their classes."""
        if not features:
            raise ConfigError(f"{who}: no training sequences")
        classes = None
        for i, x in enumerate(features):
            if x.sample_labels is None or "classes" not in x.meta:
                raise ConfigError(f"{who} is a per-sample classifier: training sequence {i} has no per-sample "
                                  f"labels (use a task whose trials label their samples, e.g. task=leadthrough)")
            c = tuple(x.meta["classes"])
            if classes is not None and c != classes:
                raise ConfigError(f"{who}: training sequences disagree on their classes ({classes} vs {c})")
            classes = c
        X = np.concatenate([np.asarray(x.values, float) for x in features])
        check_finite(X, "training rows")
        y = np.concatenate([np.asarray(x.sample_labels, np.int64) for x in features])
        return X, y, classes

    def _score_rows(self, t, X):
        return 1.0 - self._proba_rows(t, X)[:, :1]

    @property
    def threshold(self) -> float:
        return 0.5

    def predict(self, x: FeatureSeq) -> np.ndarray:
        """(N,) class of each row (indices of ``classes_``), the vote applied."""
        self.check_fitted()
        check_finite(x.values, "feature sequence")
        return vote_filter(self._decide_rows(np.asarray(x.t, float), np.asarray(x.values, float)), self.vote)

    def alarm(self, x: FeatureSeq) -> np.ndarray:
        return self.predict(x) != 0

    def monitor(self) -> "ClassifierMonitor":
        self.check_fitted()
        return ClassifierMonitor(self)


def vote_filter(decided: np.ndarray, vote: tuple[int, int] | None) -> np.ndarray:
    """The classes of ``decided`` (N,) after the vote of a SampleClassifier: at sample
    i the class held by at least ``needed`` of decisions i-length+1..i (fewer at the
    start), else 0; None: unchanged."""
    decided = np.asarray(decided, np.int64)
    if vote is None:
        return decided
    length, needed = vote
    n, C = len(decided), int(decided.max(initial=0)) + 1
    onehot = np.zeros((n + 1, C), np.int64)
    onehot[np.arange(1, n + 1), decided] = 1
    csum = np.cumsum(onehot, axis=0)
    lo = np.maximum(np.arange(1, n + 1) - length, 0)
    counts = csum[1:] - csum[lo]
    best = np.argmax(counts, axis=1)
    return np.where(counts[np.arange(n), best] >= needed, best, 0)


class ClassifierMonitor(Monitor):
    """Online use of a fitted SampleClassifier: ``classify(t, x_t)`` once per sample
    returns the class (after the vote) that ``predict`` gives on the same samples;
    ``update(t, x_t)`` returns whether it is not the rest class."""

    def reset(self) -> None:
        super().reset()
        self._buf: list[int] = []

    def classify(self, t: float, x_t: Any) -> int:
        t, x = self.accept(t, x_t)
        c = int(self.detector._decide_rows(np.array([t], float), x[None, :])[0])
        vote = self.detector.vote
        if vote is None:
            return c
        self._buf.append(c)
        if len(self._buf) > vote[0]:
            del self._buf[0]
        best = max(set(self._buf), key=lambda k: (self._buf.count(k), -k))
        return best if self._buf.count(best) >= vote[1] else 0

    def update(self, t: float, x_t: Any) -> bool:
        fire = self.classify(t, x_t) != 0
        if fire:
            self.alarms.append(float(t))
        return fire


# ---------------------------------------------------------------------------------------
# Protocols
# ---------------------------------------------------------------------------------------
class Protocol(Plugin, ABC):
    """What one experiment does with the other plugins: which trials train and which
    test, what is fitted, what is measured and logged. Config group ``protocol``:
    ``train_test`` (the default: fit on training trials, judge the test trials),
    ``tpem_paper``, ``door_paper`` or a third party's (entry-point group
    ``framework.protocols``). ``python -m framework`` builds it, calls ``check(ctx)``
    before anything is simulated, ``run(ctx)`` inside one MLflow run (its metrics are
    logged), then prints ``summary(metrics)``.

    ``ctx`` (framework.experiment.Context) is how a protocol reaches everything else; it
    never imports a plugin: ``ctx.seed`` (the experiment's one seed: derive every random
    draw from it), ``ctx.workers``, ``ctx.figures``, ``ctx.cfg``; ``ctx.selected(kind)``
    (the plugin name a config group selects, None where the group is not set, e.g. no
    ``dataset``); ``ctx.build(kind[, name], **params)`` (a plugin of the composed group,
    or by registered name: the composed group's parameters apply where it selects the
    same plugin, else the constructor's defaults; ``params`` override either);
    ``ctx.plugin(kind, name)`` (the class); ``ctx.specs(task, counts, split)`` (seeded
    TrialSpecs); ``ctx.simulate(task, robot, backend, specs)``, ``ctx.simulate_many(jobs)``,
    ``ctx.simulate_achieved(jobs)`` (cached; unachieved trials drawn again);
    ``ctx.map(fn, items, cost=...)`` (independent work in the worker processes);
    ``ctx.tracker`` (log_metrics, log_figure, log_text; set once the run started).

    The config groups a protocol builds from (``ctx.build(kind)``, or by the name the
    group selects) are logged as the run's params; groups it never reads are left out,
    so an ignored ``task`` or ``robot`` is not recorded as if used."""

    def check(self, ctx) -> None:
        """Build what the run needs and raise ConfigError/UnsupportedError for anything
        wrong, before simulating."""

    @abstractmethod
    def run(self, ctx) -> dict[str, float]:
        """Do the protocol, log figures and tables through ``ctx.tracker``, return metrics."""

    def run_name(self) -> str:
        """What the run ran, the start of the MLflow run's name (default: the protocol's
        registered name); the core adds the command-line overrides that it does not
        already say (``framework.tracking.name_run``), for every protocol alike."""
        return self.plugin_name or type(self).__name__

    def tags(self) -> dict[str, str]:
        """Extra MLflow tags of the run (the core adds ``protocol``)."""
        return {}

    def outputs(self) -> dict[str, Any]:
        """What ``framework.experiment.run_experiment`` returns besides metrics and run id."""
        return {}

    def summary(self, metrics: dict[str, float]) -> str:
        return "\n".join(f"{k:<40} {v:.4g}" for k, v in sorted(metrics.items()))
