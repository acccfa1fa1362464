"""Box-shaped connector insertion with a latching detent (the CITR paper's "insert"
variants: an Ethernet plug, a USB plug): a plug held in the gripper is pushed into its
socket along the socket axis until it clicks, then tugged to check that it holds.

Skill
    The robot stands unloaded with the plug tip ``start_gap`` in front of the socket
    (calibration: the mean external-torque estimate of this standstill is subtracted
    afterwards). Recording starts (t = 0) with ``approach``: the Cartesian impedance
    set-point brings the tip to the entry. ``insert`` moves it along S z to the full
    mating depth plus ``push_force`` / stiffness (min-jerk), so the plug ends pressed on
    the socket floor with ``push_force``. (The latch presses the plug on the socket's
    opposite side, so the push near full depth has to overcome friction on both sides,
    about 2 mu x 11 N: with 5 N half of the RJ45 plugs stopped on the land.) ``hold``
    keeps it, ``tug`` pulls the set-point back to ``tug_force`` / stiffness in front of
    the full depth (a latched plug is then pulled with about ``tug_force``, a loose one
    follows), ``check`` holds that. The
    set-point plan is precomputed for every cycle (``Skill.prepare``). Controller:
    framework.control.CartesianImpedance, the robot's stiffness, the *modelled* dynamics.

Outcomes
    success      the plug clicks in: the latch (RJ45) or the detent follower (USB) is
                 pushed aside by the plug's ramp through contact, snaps back behind the
                 plug's shoulder or into its window, and the tug does not pull it out.
                 onset None.
    upside_down  the plug was grasped turned 180 degrees about its axis: RJ45, the
                 latch tab meets the jack's solid side (there is a slot for it on the
                 other side only) and the plug jams a few mm inside the entry; USB, the
                 plug's contact carrier meets the receptacle's tongue. onset: the time the
                 plug reaches the blocking part (RJ45: the tab's front at the entry face;
                 USB: first contact with the tongue).
    no_latch     RJ45: a plug whose latch tab broke off; USB: a receptacle whose detent
                 spring is gone. The plug slides in without a click and the tug pulls it
                 back out. onset: the time the plug passes the depth where the click
                 would have begun (RJ45: the tab's ramp at the latch; USB: the tip at the
                 follower).
    no_plug      the gripper closed on nothing: no contact. onset: the time the insertion
                 set-point reaches the socket's entry face.
    unachieved   the requested outcome did not physically happen (a success without a
                 click or pulled out by the tug, an upside-down plug that went in, a
                 latchless plug that did not go in): meta ``requested`` and ``unachieved``
                 say what and why (framework.trial.UNACHIEVED).

Signals (the robot's control rate, t from the start of ``approach``; B = robot base, S =
skill frame)
    q, dq, pose_B_E, wrench_B and the robot's own (tau, tau_ext; ft_E on a UR5e, ...).
    wrench_S (6): wrench_B in S axes. S: origin at the believed socket entry centre on
    its face, z along the insertion axis into the socket (= -z of B), x along the plug's
    width, y along its height towards the latch side. Insertion resistance gives
    negative F_z in S, the tug of a latched plug positive F_z.

Physics model (every engine; the scene is primitive boxes, one convex hull and one
mechanism, all through the Sim contract)
    Socket frame K = S displaced by the sampled entry offset (S x-y). The housing is a
    static compound of boxes: a rectangular bore (plug section + ``clearance``) with
    45 degree entry chamfers of ``chamfer`` on its four edges, a floor at the mating
    depth, and per connector:
      rj45  a slot above the bore's +y side for the latch tab (tab width + 0.6 mm);
      usb   a window in the -y wall where the detent follower sits, and the tongue
            (the receptacle's contact carrier, a separate static body) hanging from the
            +y wall, ``tongue_gap`` deep from the face.
    The latch is a mechanism (Sim.add_mechanism): a fixed base at K and one link on a
    prismatic joint along K y (RJ45: +y, away from the bore; USB: -y), resting on its
    joint limit. Every control cycle the task applies the spring to it through
    Mechanism.apply: -(``latch_preload`` + ``latch_rate`` x lift) - ``latch_damping`` x
    rate. Nothing else moves it: the plug pushes it aside by contact.
      rj45  the catch is a box in the slot, ``latch_engagement`` below the tab's top.
            The plug (a box of the plug section) carries the tab as a convex hull on its
            +y face: a ramp rising ``latch_height`` over ``ramp_length``, a flat land of
            ``land_length`` and a square shoulder. The ramp lifts the catch (force rising
            with the spring and the ramp's slope), the land slides under it (friction
            only: the drop), the catch snaps down behind the shoulder; pulling back,
            the shoulder's face meets the catch's flat face: no cam, the plug is held.
            The real RJ45 has the spring on the plug (the tab is a cantilever pressed
            down by the jack's entry, its shoulders catching on a ledge inside the jack);
            the Sim contract's grasp holds one rigid body, so here the spring sits in
            the socket and the rigid profile on the plug. The pair's force-deflection
            along the insertion axis is the same; the catch's mass (``latch_mass``)
            stands for the tab's.
      usb   the follower is a square bar (side ``follower_size``, along K x) turned so
            that one edge reaches ``follower_protrusion`` past the bore's -y wall at
            ``follower_depth``: the bent bump of a receptacle's detent spring, with an
            entry ramp at ``follower_angle`` to the axis and a steeper exit ramp (90
            degrees - follower_angle). The plug is a U of boxes (the contact carrier
            below, two side rails around the tongue) with a window ``window_depth``
            deep and ``window_length`` long in its -y face, where the follower sits at
            full depth. The follower presses the plug against the opposite side; the
            plug's front edge climbs the entry ramp (the insertion peak), the follower
            slides along the plug (friction: the drop), falls into the window (the
            detent) and holds the plug against the tug: pulling out, the window's edge
            has to climb the steep exit ramp (the extraction force). (A round follower,
            a capsule, was tried first: on Drake the plug's front edge stopped on it
            without moving it, the box-capsule contact normal pointing along the axis.)
    The grasp is the Sim's rigid attachment of the plug body (mass ``plug_mass`` with
    inertia ``plug_inertia``: plug and clamped finger tips, as the key task's key). The
    plug carries friction 1.0, housing and latch the sampled mu: every engine's rule of
    combining two coefficients then gives the plug's contacts mu.
    The RJ45 onset of ``upside_down`` is read from the simulated plug pose (the tab's
    front passing the entry face), since the tab and the plug body are one rigid body
    whose contacts with the housing the engines do not tell apart.

Source
    The CITR paper's insertion classes (Ethernet insertions on the Franka and UR5e, a USB
    plug on the UR10e). Dimensions:
      usb   USB 2.0 specification, chapter 6 (Standard-A): plug shell 12.0 x 4.5 mm,
            receptacle opening 12.5 x 5.12 mm (clearances 0.5 and 0.62 mm). Insertion
            force at most 35 N, extraction force at least 10 N (the specification's
            mechanical table, quoted from memory). Used here: a detent that gives
            insertion peaks of 11-19 N (measured below) and, by its 55 degree exit
            ramp, an extraction force of about (tan 55 + mu) / (1 - mu tan 55) = 3 times
            its spring force, some 25-30 N (estimate; the tug pulls with 6 N only, so
            it is not measured). The carrier, tongue and window sizes are estimates from drawings of
            common receptacles and plugs.
      rj45  8P8C modular plug (FCC 47 CFR 68.500, IEC 60603-7): plug width 11.68 mm
            (0.460 in); the body height (8.0 mm), the jack opening (0.25 mm clearance
            on both sides, jack 11.94 mm = 0.470 in wide), the tab (6 mm wide, 1.2 mm
            shoulder) and the depth are estimates from commercial plug and jack drawings.
            IEC 60603-7 asks at most 20 N insertion force and a latch that holds at least
            50 N (quoted from memory); the latch here holds by contact, to whatever the
            engine's contact gives.
    Springs (estimates): the RJ45 tab about 5 N preload + 8 N/mm, the USB detent spring
    about 8 N preload + 10 N/mm (both give insertion peaks of 5-20 N). Friction: plastic
    on plastic or plated steel on steel 0.3 (engineering tables give 0.2-0.5).

Measured (Franka, default parameters, seeds 0-2; pybullet 3.2.7, MuJoCo 4.1, Drake)
    Insertion force peak: the largest press force of wrench_B (the robot's joint-torque
    estimate, +F_z in B) between the start of ``insert`` and the click, N:
                 pybullet     MuJoCo      Drake
        usb      13.4-15.3    11.0-12.1   15.6-18.5
        rj45      9.3-11.2     7.8-9.2     9.4-11.6
    (Seeds 0-7 on pybullet with the tests' 1 s insertion: usb 14.0-18.0, rj45 9.3-17.5,
    every one latched.) Every trial of the table latched: RJ45, the catch back on its
    limit behind the shoulder, the plug 0.2-0.3 mm out of full depth under the tug; USB,
    the follower 0.07-0.09 mm lifted in the window, the plug 0-0.8 mm out (the window's
    play; MuJoCo 0.8 mm). After the click the plug knocks on the socket floor (the arm's
    stored spring released): the largest force of the insertion, up to about 40 N. The
    UR5e (flange sensor; pybullet, seed 0) latches both (peaks: usb 17.6 N, rj45
    13.1 N), the UR10e too, but its current-based estimate has +-5 N of noise and
    transients of 50-85 N for 20 ms while the plug moves (without a latch as well).
    Upside-down plugs jam at 1.4-1.5 mm (USB, on the tongue) and 7.4-8.2 mm (RJ45, the
    tab's ramp on the entry); latchless plugs come 1.7-4 mm back out in the
    tug (seeds 0-5: the tug's set-point 3 mm back, plus the model's gravity error). One
    4 s trial takes 5-15 s on a loaded core.
"""
from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from framework.control import CartesianImpedance, PlannedSkill, Target, reach, rollout, skill_meta, trial_signals
from framework.geometry import Q_DOWN, matrix_to_quat, min_jerk, quat_to_matrix
from framework.interfaces import Backend, Robot, Task
from framework.params import in_range, integer_at_least, non_negative, one_of, positive
from framework.trial import UNACHIEVED, Trial
from plugins.tasks.motion import SKILL_RULES, check_friction_spread, optional_point, sample_friction, sample_offset

_I = (0.0, 0.0, 0.0, 1.0)
_S2 = math.sqrt(0.5)
_WALL = 0.002  # m, housing wall thickness (estimate)
_FLOOR = 0.002  # m, thickness of the socket floor
_SLOT_EXTRA = 3e-4  # m, per side between the RJ45 tab and its slot
_SLOT_HEIGHT = 0.004  # m, height of the RJ45 slot's side walls above the bore
_CATCH_HEIGHT = 0.0015  # m, RJ45 catch box height (K y)
_CATCH_THICK = 0.0015  # m, RJ45 catch box thickness along the insertion axis
_CATCH_PLAY = 3e-4  # m, axial play between the latched shoulder and the catch
_RAIL = 0.001  # m, USB plug side rails (the shell's side walls), thickness along x
_CARRIER_TOP = -5e-5  # m, top of the USB plug's contact carrier in P y
_TONGUE_GAP_Y = 3e-4  # m, between the USB tongue and the plug's carrier and rails
_FOLLOWER_LENGTH = 0.005  # m, USB follower bar's length along x (a detent spring's width: estimate)
_UPSIDE_DOWN = (0.0, 0.0, 1.0, 0.0)  # 180 degrees about the plug axis

#: the connectors: section (m), mating depth of the socket (m), the latch kind, and the
#: defaults of the latch parameters that differ (see the module docstring's Source)
CONNECTORS = {
    "usb": {"width": 0.012, "height": 0.0045, "clearance": (5e-4, 6.2e-4), "depth": 0.012, "latch": "detent"},
    "rj45": {"width": 0.01168, "height": 0.008, "clearance": (2.6e-4, 2.5e-4), "depth": 0.015, "latch": "tab"},
}


def _box(lo, hi, q=_I):
    """A Box spanning the corners lo..hi (3 each, m; axis-aligned before ``q``)."""
    from framework.scene import Box
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    return Box(tuple(0.5 * (hi - lo)), tuple(0.5 * (hi + lo)) + tuple(q))


def _optional_non_negative(v):
    return None if v is None or non_negative(v) is None else "null (the connector's default) or a number >= 0"


class _PlugSkill(PlannedSkill):
    """Approach, insert, hold, tug, check: the set-point of the plug tip's depth along S
    z (precomputed in ``prepare``). Every cycle the latch spring acts on the latch's
    simulated joint state; after every step the tip depth and the latch lift are read."""

    def __init__(self, task: "PlugTask", robot, S, times, start, sim, plug, latch, geom, probe):
        self.task, self.sim, self.plug, self.latch, self.geom, self.probe = task, sim, plug, latch, geom, probe
        t_app, t_ins, t_hold, t_tug, t_chk = self.times = times
        self.starts = np.cumsum([0.0, t_app, t_ins, t_hold, t_tug])
        self.duration = float(self.starts[-1] + t_chk)
        self.phases = [[n, float(s)] for n, s in zip(("approach", "insert", "hold", "tug", "check"), self.starts)]
        K = robot.cart_stiffness_trans
        D = geom["depth"]
        self.z_entry = -5e-4
        self.z_full = D + task.push_force / K
        self.z_tug = D - task.tug_force / K
        R_BS = quat_to_matrix(S[3:])
        self.p_tcp0 = S[:3] - R_BS[:, 2] * task.plug_stickout
        self.ez = R_BS[:, 2].copy()
        self.start = start[:3]
        self.onset = None
        self.depths, self.lifts = [], []
        self._target = Target(self.start.copy(), Q_DOWN)
        self._force = np.zeros(1)
        self.spring = task.spring
        #: the lift (m, away from the plug) is +joint position for the RJ45 catch, - for the USB follower
        self.sign = 1.0 if task.connector == "rj45" else -1.0

    def setpoints(self, t: np.ndarray) -> np.ndarray:
        """Tip depth (m) along S z at the times t (s, >= 0; array)."""
        gap, s = self.task.start_gap, self.starts
        t_app, t_ins, _, t_tug, _ = self.times
        t = np.asarray(t, float)
        z = np.full(t.shape, self.z_tug)
        a = t < s[1]
        i = ~a & (t < s[2])
        h = ~a & ~i & (t < s[3])
        g = ~a & ~i & ~h & (t < s[4])
        z[a] = -gap + (gap + self.z_entry) * min_jerk(t[a] / t_app)
        z[i] = self.z_entry + (self.z_full - self.z_entry) * min_jerk((t[i] - s[1]) / t_ins)
        z[h] = self.z_full
        z[g] = self.z_full + (self.z_tug - self.z_full) * min_jerk((t[g] - s[3]) / t_tug)
        return z

    def time_at_depth(self, depth: float) -> float:
        """First time (s) the nominal set-point reaches the tip depth ``depth`` (m)."""
        ts = np.linspace(0.0, self.starts[2], 8001)
        z = self.setpoints(ts)
        return float(ts[np.argmax(z >= depth)]) if np.any(z >= depth) else float(self.starts[2])

    def positions(self, t: np.ndarray) -> np.ndarray:
        P = np.empty((len(t), 3))
        P[:] = self.start
        run = t >= 0
        P[run] = self.p_tcp0 + self.setpoints(t[run])[:, None] * self.ez
        return P

    def command(self, k, t, state):
        if self.latch is not None:
            pre, rate = self.spring
            jp, jv = self.latch.states()
            sgn = self.sign
            self._force[0] = -sgn * (pre + rate * sgn * jp[0]) - self.task.latch_damping * jv[0]
            self.latch.apply(self._force)
        return super().command(k, t, state)

    def observe(self, k, t):
        if t < 0:
            return
        if self.plug is not None:
            self.depths.append(self.geom["tip_depth"]())
        if self.latch is not None:
            self.lifts.append(self.sign * float(self.latch.states()[0][0]))
        probe = self.probe
        if probe is not None and self.onset is None:
            if probe[0] == "contact" and self.sim.in_contact(self.plug, probe[1]):
                self.onset = t + self.sim.timestep
            elif probe[0] == "depth" and self.depths and self.depths[-1] >= probe[1]:
                self.onset = t + self.sim.timestep


class PlugTask(Task):
    __doc__ = __doc__

    plugin_name: ClassVar[str] = "plug"
    outcomes: ClassVar[tuple[str, ...]] = ("success", "upside_down", "no_latch", "no_plug")
    version: ClassVar[int] = 1
    robots: ClassVar[tuple[str, ...]] = ()  # any robot with what `needs` lists
    needs: ClassVar[tuple[str, ...]] = ("gripper",)
    backends: ClassVar[tuple[str, ...]] = ("pybullet", "mujoco", "drake")
    signals: ClassVar[tuple[str, ...]] = ("q", "dq", "pose_B_E", "wrench_B", "wrench_S")
    adds: ClassVar[tuple[str, ...]] = ("wrench_S",)

    param_rules = {
        **SKILL_RULES,
        "connector": one_of(*CONNECTORS),
        "socket_position": optional_point(),
        "socket_offset_std": non_negative,
        "socket_offset_max": non_negative,
        "chamfer": positive,
        "plug_length": positive,
        "plug_stickout": positive,
        "plug_mass": positive,
        "plug_inertia": positive,
        "latch_preload": _optional_non_negative,
        "latch_rate": _optional_non_negative,
        "latch_damping": non_negative,
        "latch_mass": positive,
        "latch_height": positive,
        "latch_engagement": positive,
        "ramp_length": positive,
        "land_length": non_negative,
        "tab_offset": positive,
        "tab_width": positive,
        "follower_size": positive,
        "follower_angle": in_range(0.2, 0.75),
        "follower_protrusion": positive,
        "follower_depth": positive,
        "window_depth": positive,
        "window_length": positive,
        "tongue_gap": positive,
        "tug_force": positive,
        "start_gap": positive,
        "approach_time": positive,
        "insert_time": positive,
        "tug_time": positive,
        "check_time": positive,
        "timing_jitter": in_range(0.0, 0.3),
        "solver_iterations": integer_at_least(1),
    }

    def __init__(self, connector: str = "rj45", socket_position: tuple | None = None,
                 socket_offset_std: float = 1e-4, socket_offset_max: float = 3e-4, chamfer: float = 5e-4,
                 plug_length: float = 0.045, plug_stickout: float = 0.035, plug_mass: float = 0.03,
                 plug_inertia: float = 1e-5, friction: float = 0.3, friction_spread: float = 0.05,
                 latch_preload: float | None = None, latch_rate: float | None = None, latch_damping: float = 5.0,
                 latch_mass: float = 0.02, latch_height: float = 0.0012, latch_engagement: float = 8e-4,
                 ramp_length: float = 0.004, land_length: float = 0.0025, tab_offset: float = 0.006,
                 tab_width: float = 0.006, follower_size: float = 0.002,
                 follower_angle: float = 0.61, follower_protrusion: float = 9.5e-4,
                 follower_depth: float = 0.004, window_depth: float = 2.5e-4, window_length: float = 0.002,
                 tongue_gap: float = 0.0015, push_force: float = 10.0, tug_force: float = 6.0,
                 start_gap: float = 0.003, settle_time: float = 0.3, approach_time: float = 0.4,
                 insert_time: float = 2.0, hold_time: float = 0.3, tug_time: float = 0.8, check_time: float = 0.4,
                 timing_jitter: float = 0.05, solver_iterations: int = 50):
        self._store_params(locals())

    # -- parameters ------------------------------------------------------------------------
    @property
    def spring(self) -> tuple[float, float]:
        """(preload N, rate N/m) of the latch spring: the parameters, or the connector's
        default where None (RJ45 tab 5 N + 8 N/mm, USB detent 8 N + 10 N/mm; estimates)."""
        pre, rate = {"rj45": (5.0, 8000.0), "usb": (8.0, 10000.0)}[self.connector]
        return (pre if self.latch_preload is None else self.latch_preload,
                rate if self.latch_rate is None else self.latch_rate)

    def _validate_extra(self) -> None:
        from framework.errors import ConfigError
        c = CONNECTORS[self.connector]
        if self.plug_stickout >= self.plug_length:
            raise ConfigError("plug: plug_stickout must be shorter than plug_length (the fingers hold the rest)")
        if self.plug_stickout <= c["depth"] + 0.002:
            raise ConfigError(f"plug: plug_stickout must exceed the {self.connector} socket depth "
                              f"{c['depth']} m by 2 mm (the fingers stay outside the socket)")
        if self.connector == "rj45":
            if self.latch_engagement >= self.latch_height:
                raise ConfigError("plug: latch_engagement must be below latch_height (the catch rests above the plug)")
            shoulder = self.tab_offset + self.ramp_length + self.land_length
            if shoulder + _CATCH_PLAY + _CATCH_THICK + self.chamfer > c["depth"]:
                raise ConfigError(f"plug: tab_offset + ramp_length + land_length = {shoulder:.4f} m leaves no room "
                                  f"for the catch inside the {c['depth']} m deep jack")
            if self.tab_width >= c["width"] - 0.002:
                raise ConfigError("plug: tab_width must be at least 2 mm narrower than the plug")
        else:
            if self.window_depth >= self.follower_protrusion:
                raise ConfigError("plug: window_depth must be below follower_protrusion (the follower rests in the window)")
            th, h = self.follower_angle, 0.5 * self.follower_size
            reach_max = 2 * h * min(math.sin(th), math.cos(th)) - 1e-4
            if self.follower_protrusion >= reach_max:
                raise ConfigError(f"plug: follower_protrusion must be below {reach_max:.5f} m (the follower bar's "
                                  "edge above its neighbours, less 0.1 mm), or the bar's body enters the bore")
            z0, z1 = self._follower_span()
            if z0 < self.chamfer + 5e-4 or z1 > c["depth"] - 0.5 * self.window_length - 5e-4:
                raise ConfigError(f"plug: follower_depth {self.follower_depth} m puts the follower ({z0:.4f}-"
                                  f"{z1:.4f} m deep) outside the receptacle's wall between the chamfer and the window")
            if self.tongue_gap >= self.follower_depth:
                raise ConfigError("plug: tongue_gap must be below follower_depth")
        check_friction_spread(self)

    def nominal_duration(self) -> float:
        """Duration of the recorded skill without timing jitter, s."""
        return self.approach_time + self.insert_time + self.hold_time + self.tug_time + self.check_time

    def skill_frame(self, robot: Robot) -> np.ndarray:
        """Pose (7,) of S in B: believed socket entry centre (``socket_position``, or the
        robot's ``work_point`` when None), z into the socket (down)."""
        where = robot.work_point if self.socket_position is None else self.socket_position
        return np.concatenate((np.asarray(where, float), Q_DOWN))

    # -- geometry (K: socket frame, z into the socket, y towards the latch side) -----------
    def _section(self):
        c = CONNECTORS[self.connector]
        W, H = c["width"], c["height"]
        a, b = 0.5 * (W + c["clearance"][0]), 0.5 * (H + c["clearance"][1])
        return W, H, a, b, c["depth"]

    def _side(self, n_axis: int, sgn: float, g: float, t_range, z_ranges, thick: float, chamfer: bool = True):
        """Wall boxes of one side of the bore: normal along K axis ``n_axis`` (0 x, 1 y)
        pointing ``sgn``, inner face at ``g``, tangential span ``t_range`` (the other
        axis), the deep wall over ``z_ranges`` (below the chamfer), the entry ring and a
        45 degree facet (a tilted box) over the chamfer."""
        ch, t_axis = self.chamfer, 1 - n_axis
        shapes = []

        def span(n0, n1, z0, z1):
            lo, hi = np.zeros(3), np.zeros(3)
            lo[n_axis], hi[n_axis] = sorted((sgn * n0, sgn * n1))
            lo[t_axis], hi[t_axis] = t_range
            lo[2], hi[2] = z0, z1
            return _box(lo, hi)

        for z0, z1 in z_ranges:
            shapes.append(span(g, g + thick, z0, z1))
        if chamfer:
            shapes.append(span(g + ch, g + thick, 0.0, ch))
            tk = 0.001
            e1 = np.zeros(3)
            e1[n_axis], e1[2] = sgn * _S2, -_S2  # along the facet, from (g, ch) to (g + ch, 0)
            e2 = np.zeros(3)
            e2[t_axis] = 1.0
            R = np.column_stack((e1, e2, np.cross(e1, e2)))
            c = np.zeros(3)
            c[n_axis] = sgn * (g + ch / 2 + tk / 2 * _S2)
            c[t_axis] = 0.5 * sum(t_range)
            c[2] = ch / 2 + tk / 2 * _S2
            from framework.scene import Box
            shapes.append(Box((ch * _S2, 0.5 * (t_range[1] - t_range[0]), tk / 2), tuple(c) + tuple(matrix_to_quat(R))))
        else:
            shapes.append(span(g, g + thick, 0.0, self.chamfer))
        return shapes

    def _housing_shapes(self) -> list:
        W, H, a, b, D = self._section()
        T, ch = _WALL, self.chamfer
        deep = [(ch, D)]
        shapes = []
        y_top = b + (_SLOT_HEIGHT if self.connector == "rj45" else T)
        for s in (1.0, -1.0):  # +-x walls over the whole height (the RJ45 slot included)
            shapes += self._side(0, s, a, (-b - T, y_top), deep, T)
        if self.connector == "rj45":
            shapes += self._side(1, -1.0, b, (-a - T, a + T), deep, T)
            ws = 0.5 * self.tab_width + _SLOT_EXTRA
            for s in (1.0, -1.0):  # the +y wall beside the slot, as high as the slot's sides
                t_range = (ws, a + T) if s > 0 else (-a - T, -ws)
                shapes += self._side(1, 1.0, b, t_range, deep, _SLOT_HEIGHT)
        else:
            z0, z1 = self._follower_span()
            shapes += self._side(1, -1.0, b, (-a - T, a + T), [(ch, z0 - 3e-4), (z1 + 3e-4, D)], T)
            shapes += self._side(1, 1.0, b, (-a - T, a + T), deep, T)
        shapes.append(_box((-a - T, -b - T, D), (a + T, y_top, D + _FLOOR)))
        return shapes

    def _tongue_shapes(self) -> list:
        W, H, a, b, D = self._section()
        half = 0.5 * W - _RAIL - _TONGUE_GAP_Y
        return [_box((-half, _CARRIER_TOP + _TONGUE_GAP_Y, self.tongue_gap), (half, b + 1e-4, D))]

    def _plug_parts(self, with_latch: bool):
        """(hull vertices or None, boxes) of the plug in its frame P: origin at the tip's
        centre, z towards the tip (the plug extends to -z), y towards the latch side."""
        W, H, a, b, D = self._section()
        L = self.plug_length
        if self.connector == "rj45":
            boxes = [_box((-W / 2, -H / 2, -L), (W / 2, H / 2, 0.0))]
            if not with_latch:
                return None, boxes
            z0 = -self.tab_offset
            z1 = z0 - self.ramp_length
            z2 = z1 - self.land_length
            h, y0, w = self.latch_height, H / 2 - 2e-4, self.tab_width / 2
            prof = [(z0, H / 2), (z1, H / 2 + h), (z2, H / 2 + h), (z2, y0), (z0, y0)]
            verts = tuple((x, y, z) for x in (-w, w) for z, y in prof)
            return verts, boxes
        # usb: contact carrier (its -y face with the window) and the two side rails
        d, zp0 = self.window_depth, D - self.follower_depth - 0.5 * self.window_length
        boxes = [_box((-W / 2, -H / 2 + d, -L), (W / 2, _CARRIER_TOP, 0.0)),
                 _box((-W / 2, -H / 2, -zp0), (W / 2, -H / 2 + d + 1e-4, 0.0)),
                 _box((-W / 2, -H / 2, -L), (W / 2, -H / 2 + d + 1e-4, -zp0 - self.window_length))]
        for s in (1.0, -1.0):
            x0, x1 = sorted((s * W / 2, s * (W / 2 - _RAIL)))
            boxes.append(_box((x0, _CARRIER_TOP - 1e-4, -L), (x1, H / 2, 0.0)))
        return None, boxes

    def _latch_link(self, mu: float):
        """The latch's MechLink in K (joint position 0 = at rest on its limit)."""
        from framework.scene import Box, MechLink
        W, H, a, b, D = self._section()
        if self.connector == "rj45":
            e, h = self.latch_engagement, self.latch_height
            shoulder_depth = D - (self.tab_offset + self.ramp_length + self.land_length)
            z_c = shoulder_depth - _CATCH_PLAY - _CATCH_THICK / 2
            y_c = H / 2 + h - e + _CATCH_HEIGHT / 2
            half = (0.5 * self.tab_width - 5e-4, _CATCH_HEIGHT / 2, _CATCH_THICK / 2)
            return MechLink([Box(half)], "prismatic", (0.0, 1.0, 0.0), origin=(0.0, y_c, z_c) + _I,
                            mass=self.latch_mass, limits=(0.0, e + 0.001), friction=mu, rgba=(0.9, 0.9, 0.85, 1))
        # a square bar along K x turned about x so that one edge points into the bore: its
        # faces beside that edge are the entry ramp (follower_angle to the axis) and the
        # steeper exit ramp (90 degrees - follower_angle)
        h, th = 0.5 * self.follower_size, self.follower_angle
        y_c = -b + self.follower_protrusion - h * (math.cos(th) + math.sin(th))
        z_c = self.follower_depth - h * (math.cos(th) - math.sin(th))
        q = (-math.sin(th / 2), 0.0, 0.0, math.cos(th / 2))
        bar = Box((0.5 * _FOLLOWER_LENGTH, h, h), (0.0, 0.0, 0.0) + q)
        return MechLink([bar], "prismatic", (0.0, 1.0, 0.0), origin=(0.0, y_c, z_c) + _I,
                        mass=self.latch_mass, limits=(-self.follower_protrusion - 5e-4, 0.0), friction=mu,
                        rgba=(0.8, 0.75, 0.5, 1))

    # -- run --------------------------------------------------------------------------------
    def run(self, robot: Robot, backend: Backend, outcome: str, seed: int) -> Trial:
        self.check_run(robot, backend, outcome)
        rng = np.random.default_rng(seed)
        off = sample_offset(rng, self.socket_offset_std, self.socket_offset_max)
        mu = sample_friction(rng, self.friction, self.friction_spread)
        jit = 1.0 + rng.uniform(-self.timing_jitter, self.timing_jitter, 5)
        times = tuple(float(x) for x in np.array([self.approach_time, self.insert_time, self.hold_time,
                                                   self.tug_time, self.check_time]) * jit)
        noise_seed = int(rng.integers(2**31))
        with backend.create(robot, seed=seed) as sim:
            return self._run(sim, robot, backend.plugin_name, outcome, seed, off, mu, times, noise_seed)

    def _run(self, sim, robot, backend_name, outcome, seed, off, mu, times, noise_seed):
        from framework.scene import ConvexHull

        model = sim.model
        S = self.skill_frame(robot)
        R_BS = quat_to_matrix(S[3:])
        W, H, a, b, D = self._section()
        q_home = np.asarray(robot.home, float)
        start = np.concatenate((S[:3] - R_BS[:, 2] * (self.start_gap + self.plug_stickout), Q_DOWN))
        q0 = reach(model, start, q_home, robot, "plug", S, "socket_position")
        sim.reset(q0)
        sim.raise_solver_iterations(self.solver_iterations)

        # -- scene: housing (static), tongue (USB), latch (mechanism), plug (in the gripper)
        K = np.concatenate((S[:3] + R_BS @ np.array([off[0], off[1], 0.0]), S[3:]))
        sim.add_body(self._housing_shapes(), tuple(K), friction=mu, rgba=(0.3, 0.3, 0.32, 1))
        tongue = None
        if self.connector == "usb":
            tongue = sim.add_body(self._tongue_shapes(), tuple(K), friction=mu, rgba=(0.2, 0.3, 0.8, 1))
        latch = None
        if not (self.connector == "usb" and outcome == "no_latch"):  # USB no_latch: the detent spring is gone
            latch = sim.add_mechanism(tuple(K), [self._latch_link(mu)])
            latch.reset([0.0])
        plug = None
        if outcome == "no_plug":
            sim.set_gripper(0.0)
        else:
            sim.set_gripper(H)
            verts, boxes = self._plug_parts(with_latch=not (self.connector == "rj45" and outcome == "no_latch"))
            if verts is None:
                # the hull (add_rigid_body needs one) is the overmold's core behind the
                # socket, inside the boxes: the mating parts stay boxes on every engine
                L, z1 = self.plug_length, -(D + 0.002)
                verts = tuple((sx * 0.25 * W, sy * 0.25 * H, z) for sx in (-1, 1) for sy in (-1, 1) for z in (-L, z1))
            plug = sim.add_rigid_body(ConvexHull(verts), boxes, mass=self.plug_mass, inertia=self.plug_inertia,
                                      friction=1.0)
            q_grasp = _UPSIDE_DOWN if outcome == "upside_down" else _I
            sim.attach_to_ee(plug, (0.0, 0.0, self.plug_stickout) + tuple(q_grasp))
            sim.ignore_robot_collisions(plug)

        ez = R_BS[:, 2]

        def tip_depth():
            return float((sim.body_pose(plug)[:3] - K[:3]) @ ez)

        geom = {"depth": D, "tip_depth": tip_depth}
        probe = None
        if outcome == "upside_down":
            probe = ("contact", tongue) if self.connector == "usb" else ("depth", self.tab_offset)
        elif outcome == "no_latch":
            probe = ("depth", self._click_start_depth())
        skill = _PlugSkill(self, robot, S, times, start, sim, plug, latch, geom, probe)
        rec = rollout(sim, robot, CartesianImpedance(robot, model, q0), skill, settle_time=self.settle_time,
                      duration=skill.duration)

        t_rec, signals = trial_signals(rec, robot, model, np.random.default_rng(noise_seed), S)
        meta = skill_meta(self, robot, backend_name, outcome, seed, skill.phases, model, S)
        meta.update(self._outcome_meta(skill, t_rec))
        meta.update({"connector": self.connector, "socket_offset_S": [float(off[0]), float(off[1])],
                     "friction": float(mu), "timing": list(times), "full_depth": float(D),
                     "latch_spring": [float(x) for x in self.spring]})
        onset = None
        if outcome == "no_plug":
            onset = skill.time_at_depth(0.0)
        elif outcome in ("upside_down", "no_latch"):
            onset = skill.onset
        label, why = outcome, self._unachieved(outcome, meta, onset)
        meta["requested"] = outcome
        if why is not None:
            label, onset = UNACHIEVED, None
            meta["unachieved"] = why
        return Trial(t=t_rec, signals=signals, label=label, onset=onset if label != "success" else None, meta=meta)

    def _click_start_depth(self) -> float:
        """Tip depth (m) at which the latch would begin to be pushed aside."""
        W, H, a, b, D = self._section()
        if self.connector == "rj45":
            shoulder_depth = D - (self.tab_offset + self.ramp_length + self.land_length)
            return shoulder_depth - _CATCH_PLAY + self.tab_offset  # the ramp's start at the catch's deep face
        return self.follower_depth - self.follower_protrusion / math.tan(self.follower_angle)

    def _ride(self) -> tuple[tuple[float, float], float]:
        """((tip depths, m, over which the latch rides on the plug before the click), the
        lift (m) by which it falls back at the click: the catch's engagement or the
        window's depth)."""
        D = CONNECTORS[self.connector]["depth"]
        if self.connector == "rj45":
            return (D - _CATCH_PLAY - self.land_length + 3e-4, D - _CATCH_PLAY - 3e-4), self.latch_engagement
        z0, z1 = self._follower_span()
        return (z1, D - 0.5 * self.window_length - (z1 - z0) / 2), self.window_depth

    def _follower_span(self) -> tuple[float, float]:
        """(first, last) depth (m) the USB follower bar occupies."""
        h, th = 0.5 * self.follower_size, self.follower_angle
        z_c = self.follower_depth - h * (math.cos(th) - math.sin(th))
        e = h * (math.cos(th) + math.sin(th))
        return z_c - e, z_c + e

    def _outcome_meta(self, skill, t_rec) -> dict:
        """The latch's story from the simulated states: depth reached, the lift while
        riding on the plug, the click (the first sample past the ride where the lift has
        fallen 0.4 of the expected drop below the ride's) and whether it held."""
        m = {"insertion_depth": None, "final_depth": None, "latch_lift_max": None, "latch_lift_ride": None,
             "latch_lift_final": None, "click_time": None, "latched": False}
        if not skill.depths:
            return m
        dep = np.array(skill.depths)
        n = len(dep)
        i_tug = int(np.searchsorted(t_rec[:n], skill.starts[3]))
        m["insertion_depth"] = float(dep[:max(i_tug, 1)].max())  # deepest before the tug, m
        m["final_depth"] = float(dep[-1])
        if not skill.lifts:
            return m
        lift = np.array(skill.lifts)
        (d0, d1), drop = self._ride()
        m["latch_lift_max"] = float(lift.max())
        m["latch_lift_final"] = float(lift[-1])
        ride = (dep >= d0) & (dep <= d1)
        if not ride.any():
            return m
        ref = float(np.median(lift[ride]))
        m["latch_lift_ride"] = ref
        fell = np.flatnonzero((dep > d1) & (lift <= ref - 0.4 * drop))
        if ref > 0.5 * drop and len(fell):
            m["click_time"] = float(t_rec[fell[0]])
            m["latched"] = bool(dep[-1] > CONNECTORS[self.connector]["depth"] - 0.001 and lift[-1] <= ref - 0.4 * drop)
        return m

    def _unachieved(self, outcome, meta, onset) -> str | None:
        D = CONNECTORS[self.connector]["depth"]
        if outcome == "success":
            if meta["click_time"] is None:
                return f"no click: the latch rose {1000 * (meta['latch_lift_max'] or 0.0):.2f} mm and did not snap back"
            if not meta["latched"]:
                return (f"not latched after the tug: tip {1000 * meta['final_depth']:.2f} mm deep of "
                        f"{1000 * D:.1f}, latch lift {1000 * meta['latch_lift_final']:.2f} mm")
        elif outcome == "upside_down":
            # jammed: no deeper than the blocking part plus the tab's ramp (RJ45) or 1 mm (USB)
            block = self.tab_offset + self.ramp_length if self.connector == "rj45" else self.tongue_gap + 0.001
            if onset is None or meta["insertion_depth"] > block:
                return f"the upside-down plug went {1000 * meta['insertion_depth']:.1f} mm in (no jam)"
        elif outcome == "no_latch":
            if meta["insertion_depth"] < D - 0.001:
                return f"the plug stopped {1000 * (D - meta['insertion_depth']):.1f} mm short"
            if meta["final_depth"] > meta["insertion_depth"] - 5e-4:
                return "the tug did not move the latchless plug"
        return None
