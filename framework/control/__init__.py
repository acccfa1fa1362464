"""Control of simulated skills: one Cartesian impedance controller
(``CartesianImpedance``), the joint position servo of rigid industrial arms
(``JointServo``), one control loop (``rollout``) that records what the robot's
sensor models need, the helpers that turn its Recording into a trial's signals and meta,
and inverse kinematics on the robot's model. A task supplies a ``Skill`` (its set-point
schedule, phases and what it senses) and its outcome logic."""
from framework.control.ik import reach, solve_ik
from framework.control.impedance import CartesianImpedance, ControlState, Target, shift_jacobian
from framework.control.servo import JointServo, JointTarget
from framework.control.rollout import PlannedSkill, Skill, rollout, skill_meta, standstill_cycles, trial_signals

__all__ = ["CartesianImpedance", "ControlState", "JointServo", "JointTarget", "PlannedSkill", "Skill", "Target", "reach", "rollout", "shift_jacobian",
           "skill_meta", "solve_ik", "standstill_cycles", "trial_signals"]
