"""What the engines' Sims share: the ``Dynamics`` queries answered by an engine's query
object of one robot, the robot *model* of estimation and control (the compiled chain
model of ``framework.control.chain`` with the link factors the engine drew), the seeded
draw of the model's mass errors (one stream per seed, so that every engine perturbs the
same links by the same factors), and the ``add_body`` rule for a single shape's pose.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from framework.control.chain import ChainModel
from framework.interfaces import Dynamics
from framework.scene import IDENTITY_POSE


class DelegatedDynamics(Dynamics):
    """``Dynamics`` answered by ``self._dyn``, an engine's query object of one robot
    (arm joints only, base frame B; see ``framework.interfaces.Dynamics``)."""

    _dyn: Dynamics

    def fk(self, q, frame=None):
        return self._dyn.fk(q, frame)

    def jacobian(self, q, frame=None):
        return self._dyn.jacobian(q, frame)

    def mass_matrix(self, q):
        return self._dyn.mass_matrix(q)

    def bias_torques(self, q, dq):
        return self._dyn.bias_torques(q, dq)

    def inverse_dynamics(self, q, dq, ddq):
        return self._dyn.inverse_dynamics(q, dq, ddq)

    def inverse_dynamics_batch(self, q, dq, ddq):
        return self._dyn.inverse_dynamics_batch(q, dq, ddq)


class HeldFingers:
    """``finger_q``: the finger joint positions (m) an engine's robot-only query object
    holds the fingers at. Setting it calls ``_fingers_moved`` (the engine's own update)
    and then ``on_fingers`` (the chain model of ``DynamicsModel`` follows)."""

    on_fingers = None
    _finger_q = np.zeros(0)

    @property
    def finger_q(self) -> np.ndarray:
        return self._finger_q

    @finger_q.setter
    def finger_q(self, value) -> None:
        self._finger_q = np.asarray(value, float)
        self._fingers_moved()
        if self.on_fingers is not None:
            self.on_fingers(self._finger_q)

    def _fingers_moved(self) -> None:
        """After ``finger_q`` changed; default: nothing."""


class DynamicsModel(DelegatedDynamics):
    """The robot model used for estimation and control (``Sim.model``): the robot's
    kinematics with link masses and inertias perturbed. Arm joints only, base frame.

    The queries are answered by ``chain``, the compiled model of the robot's URDF
    (``framework.control.chain.ChainModel``) with the factors the engine drew applied to
    the same links; ``engine`` is the engine's own query object on its perturbed copy
    (``link_names``: the links of ``mass_scale``, in order; ``finger_q``: the finger
    opening it holds, which the chain follows: ``engine.on_fingers``). Both agree to
    rounding (tests/test_chain.py); the Sims' ``control_inputs`` take J and the bias
    from ``chain``. ``fk`` stays the engine's: its quaternion has the engine's sign, as
    the Sim's own ``fk`` and ``pose`` (the chain's is one of the two signs)."""

    def __init__(self, engine, mass_scale: np.ndarray, robot):
        self.engine = engine
        #: factor applied to each non-root link's mass and inertia in the model (1 = exact)
        self.mass_scale = mass_scale
        names = list(engine.link_names)
        if len(names) != len(mass_scale):
            raise ValueError(f"{len(mass_scale)} mass factors for {len(names)} links")
        fingers = tuple(robot.finger_joints)
        self._dyn = self.chain = ChainModel(robot.urdf_path(), robot.arm_joints, frames=robot.frames,
                                            ee_frame=robot.ee_frame, mass_scale=dict(zip(names, mass_scale)),
                                            frozen=dict(zip(fingers, np.asarray(engine.finger_q, float))),
                                            base=None if robot.mounting == "table" else robot.base_pose())
        engine.on_fingers = lambda value: self.chain.set_frozen(dict(zip(fingers, np.asarray(value, float))))

    def fk(self, q, frame=None):
        return self.engine.fk(q, frame)


def model_error_rng(seed: int) -> np.random.Generator:
    """The stream that draws a Sim's model errors for ``seed`` (the same on every engine)."""
    return np.random.default_rng([int(seed), 0x9E3779B9])


def mass_factor(rng: np.random.Generator, model_error: float) -> float:
    """One link's factor on mass and inertia: 1 + model_error * N(0, 1), kept in
    [0.5, 1.5] so that no link loses or doubles its mass."""
    return float(np.clip(1.0 + model_error * rng.standard_normal(), 0.5, 1.5))


def as_slice(idx) -> slice | np.ndarray:
    """Contiguous indices (a sequence of ints) as a slice (cheaper to index with), else
    an index array."""
    idx = np.asarray(idx, dtype=int)
    if len(idx) and np.array_equal(idx, np.arange(idx[0], idx[0] + len(idx))):
        return slice(int(idx[0]), int(idx[0]) + len(idx))
    return idx


def single_shape_offset(shapes) -> tuple[tuple, tuple | None]:
    """``Sim.add_body``'s rule that a single shape's own pose moves the body frame onto
    the shape: (the shapes, that shape now at the body origin; the shape's former pose
    (7,) in the body frame, for the engine to compose onto the body's pose), or (the
    shapes, None) where the rule does not apply (several shapes, or one at the origin)."""
    shapes = tuple(shapes)
    if len(shapes) == 1 and tuple(shapes[0].pose) != IDENTITY_POSE:
        return (dataclasses.replace(shapes[0], pose=IDENTITY_POSE),), shapes[0].pose
    return shapes, None
