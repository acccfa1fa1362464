"""Screwing of the TPEM paper on a Franka Emika Panda: a 7 mm stainless screw with a
0.75 mm pitch, held in the gripper, is put into a threaded hole, turned
counter-clockwise under an axial push until its thread drops into the start of the
hole's thread, then turned clockwise and tightened against the seat. ``operation:
unscrew`` is the reverse (the CITR paper's bolt unscrewing): a tightened screw is broken
loose, turned out through regrasps and lifted out of the hole.

Skill
    Calibration: the robot stands unloaded with the screw tip ``start_gap`` above the
    hole (the mean external-torque estimate of this standstill is subtracted). Recording
    starts (t = 0) with ``insert``: the Cartesian impedance set-point lowers the screw
    into the plain upper bore until its tip is ``search_gap`` above the believed thread
    start. ``search``: the hand turns counter-clockwise (seen from above) at
    ``search_speed`` while the set-point descends in ``load_time`` to the depth that
    pushes with ``push_force``. The robot watches its TCP depth: once the push is
    established (commanded axial force above ``detect_force``), a sudden sinking by more
    than ``detect_drop`` pitches is the thread start found; it stops the turn. The
    Panda's wrist turns at most ``wrist_ccw - wrist_cw`` (about 310 degrees) in one go,
    so a longer turn is a regrasp: unload (the set-point returns to the hand's depth,
    its rate not fed forward, so the hand is not driven off the thread), open (the grasp
    constraint goes), turn the hand back in ``regrasp_time``, settle, close on the screw
    where it stands, push again. The
    search gives up after ``max_search_turns`` revolutions. ``tighten``: a regrasp to the
    counter-clockwise end of the wrist, then a clockwise turn at ``tighten_speed`` by
    ``engaged_turns`` revolutions plus ``tighten_overshoot`` plus the angle the hand
    overran the detection by (angle-controlled tightening: the torque rises once the
    head sits on the seat). ``hold`` keeps the
    set-point. Controller: tau = J^T (K e + D (v_d - v)) + b_model(q, dq) + a null-space
    term towards the start posture (its wrist angle following the set-point), J and b
    from the *modelled* dynamics.

Skill (``operation: unscrew``)
    The screw sits in the hole, its thread engaged ``bolt_turns`` revolutions beyond the
    thread start, the head on the seat, the gripper closed on it. Before the recording
    (in the standstill, before the calibration's last part) the robot tightens it
    angle-controlled (the tooth's 0.03 mm axial play plus ``tighten_overshoot``
    clockwise, at 1 rad/s) and takes the torque off again (the set-point back to the
    hand's angle): the preload is what the contacts keep (meta ``seat_force_start``, the
    engine's seat force at t = 0). ``grasp``: stand. ``breakaway``: a pull of
    ``pull_force`` (the set-point above the hand, beyond the standstill's force) and a
    slow counter-clockwise turn of 2 ``loose_angle`` at ``breakaway_speed``; once the hand
    has turned ``loose_angle`` the screw counts as loose (``turn_out``): strokes at
    ``unscrew_speed`` to the wrist's counter-clockwise end with regrasps between them
    (as above; the pull loaded again after each), the depth set-point rising a pitch per
    revolution. The pull holds the tooth against the coil above it; when the tooth
    passes the thread start nothing holds it and the screw jumps up to the set-point:
    the robot takes a drop of the pull's spring stretch by more than ``detect_drop``
    pitches for the release, stops and lifts (``lift``) the screw by ``lift_height`` in
    ``lift_time``. The turn gives up after ``bolt_turns + 0.5`` revolutions and lifts.

Outcomes
    success_first_turn   the thread start drops in within the first counter-clockwise
                         revolution of the search.
    success_second_turn  the start edge passes under the tooth before the push has set
                         in, so the first pass gives no drop; the tooth lands on the
                         thread and finds the start one revolution later.
    no_thread            the screw's lead thread is damaged (flattened to a ring that
                         cannot enter the groove): it rests on the thread crest, never
                         drops in, spins without advancing and is never tightened (the
                         ring may rock on the thread crest after a regrasp, which the robot
                         can take for a drop: meta ``engagement_time`` is then set, meta
                         ``engaged`` stays False). onset: the time at which the nominal
                         thread start would have dropped in.
    no_screw             the gripper closed on nothing. onset: the time the search
                         set-point reaches the thread start's depth (when nominal
                         contact would start).
    The thread start angle relative to the gripper is drawn from the outcome's range of
    the angle still to turn at the start of the search: above the angle turned before
    the push sets in (first turn) or below it (second turn); with a uniform angle the
    second-turn share would be ``touch_angle / (2 pi)``, about 18 % with the defaults
    (the TPEM paper found 85 % of the threads on the first revolution).

Outcomes (``operation: unscrew``; ``unachieved`` where the physics did not do it)
    success_unscrewed    the tooth leaves the thread start (the release is felt) and the
                         lift takes the screw out (final tip depth above the surface).
    long_bolt            the bolt is a pitch longer than the robot believes (one more
                         revolution of thread, the hole as before): the turn budget ends
                         with the tooth still under a coil, the lift pulls it against the
                         thread and the screw stays in. onset: the start of the lift
                         (when the believed bolt would have come out).
    no_screw             the gripper closed on nothing. onset: the start of the
                         breakaway turn (no torque, no pull from there on).
    Meta: ``rise_per_turn`` (m per counter-clockwise revolution while held and pulled,
    a line fitted to the simulation's truth), ``loose_time``, ``free_time``,
    ``screw_turns``, ``final_tip_depth``, ``out_of_hole``, ``seat_force_start``,
    ``breakaway_torque_model`` (Coulomb: the seat force times the friction at the head's
    and the thread's radii, less the lead's share) beside ``breakaway_mz_peak`` (the
    estimated M_z at its largest around the breakaway).
    Not simulated: a seized screw (one that does not break loose). Measured: the screw
    broke loose at the same time whatever the friction (pybullet: seat 0.25 or 1.0;
    MuJoCo: 0.25 or 0.91 on seat and thread, below). On pybullet the tightening leaves a
    preload of only 7-8 N (the tooth sank 0.07 mm into the ridge carrying a few N: the
    contacts yield like springs of roughly 1e5 N/m), a breakaway torque of about
    0.016 N m, far below the 0.5 N m (K_rot times the lag) the impedance needs to start
    the free hand turning; on MuJoCo the seat force is about 840 N, but its soft friction
    lets the screw creep instead of sticking.

Signals (1 kHz, t from the start of ``insert`` (unscrew: of ``grasp``); B = robot base (the world
on a table), S = skill frame)
    q, dq, tau, tau_ext, pose_B_E, wrench_B as in the peg task (see plugins/tasks/peg.py
    and robot.signals). wrench_S (6): wrench_B in S axes (S: origin at the believed hole
    centre on the surface, z along the screw axis into the hole, x towards the hole's
    thread start); pushing gives negative F_z in S, a tightening (clockwise) reaction a
    negative M_z.

Physics model (pybullet)
    Nothing but contact couples screw and hole (plugins/tasks/thread.py): the hole is a
    static compound of boxes, a plain bore (``clearance`` over the shank) entered through
    a 90 degree countersink ``countersink`` wide, and below it a single helical ridge,
    ``n_segments`` facets per revolution tilted by the helix angle; the screw is a
    compound of a head, a shank of the nominal diameter, a thinner core and one thread
    tooth at the tip. Pushed and turned counter-clockwise, the tooth
    climbs the ridge's flank and falls off its start edge by one pitch: the arm falls
    freely for about 15 ms and is stopped by the thread, and that impact and the
    impedance's recoil are the engagement vibration in the joint torques and the
    estimated wrench. Turned clockwise the tooth follows the groove under the first
    coil (axial play ``groove - tooth`` thickness), advancing a pitch per revolution,
    until the head meets the seat: a compliant contact (``seat_stiffness``, a soft joint
    such as an elastic washer) whose reaction, wedged through the thread, makes the
    torque rise with the angle. The grasp is a rigid constraint (finger-screw collisions
    off) ``grasp_offset`` below the TCP, removed and re-created by the regrasps; the
    finger opening itself is not simulated. The scene needs ``solver_iterations`` (300)
    of pybullet's solver: with 20 the light screw between the grasp constraint and the
    bore contacts yields 0.2-0.3 mm sideways under a few N and the tooth slips off the
    0.35 mm flank, with 40 the detection sees false drops, with 80 the held screw strays
    up to 0.11 mm from its grasp pose (success_first_turn, seed 1), with 300 at most
    0.045 mm on the three outcomes with a screw, at 77 % more CPU (a success_first_turn
    trial 10.3 s with 80, 18.2 s with 300; all measured; benchmarks/bench_speed.py
    --grasp). Friction:
    the screw carries 1.0, the hole and the seat the sampled coefficient (pybullet
    multiplies them). The countersink: in the insert the hand runs
    up to 0.23 mm off the hole axis (the impedance's lag, the same on every engine),
    more than the 0.1 mm clearance; without it the shank's edge landed on the flat wall
    top and stuck there on MuJoCo (pybullet's contact let it slide in). Drake is not
    supported: its welds are fixed when the plant is built, so the regrasp is impossible
    there (see thread.py).

MuJoCo (measured with tests/test_screw_task.py's short config, seeds 0-2, backend defaults)
    The held screw is part of the hand link (no grasp offset, no yield in the grasp); its
    contacts with the hole are of ``min_contact_stiffness`` (1e6 N/m) per point,
    critically damped, the seat's ``seat_stiffness`` is N/m as on pybullet, and the
    released screw's contacts are as stiff (plugins/backends/mujoco/scene.py). Every
    outcome ends as on pybullet: final tip depth 11.90-11.99 mm when engaged (pybullet
    11.96-11.98), 10.80-10.83 mm for the damaged ring (10.87-10.92), which never reports
    a drop (on pybullet its rocking does). Engagement within 0.02 s of pybullet's on four
    of the six successes, 0.28 s and 0.47 s later on the other two (a contact dump of a
    late one: the screw, tilted with the hand and unable to yield in the grasp, rests
    with its core's lower rim on the ridge's inner edge and its shank on the opposite bore
    wall until the turn frees it). Estimated M_z over the
    successes' tightening: median -0.013 to -0.030 N m (pybullet -0.005 to -0.015), 1st
    percentile -0.14 to -0.33 N m (-0.04 to -0.31). Largest sum of the screw's contact
    normal forces in one control step 106-721 N (pybullet 36-504 N), largest single
    contact 47-105 N (51-77 N as explicit pairs: the same per-contact parameters, the
    contacts in another order in the solver). Before the held pairs (MuJoCo's standard contact, whose response
    scales with the arm's effective mass) the held screw was squeezed with 4e3 N (1.6e5 N
    with 5 ms contacts) and, on seed 0, a false drop ended the search after 0.1 s. CPU
    time per trial (the thread's; median over the 12 trials, median of 3 interleaved
    passes): MuJoCo 2.0 s, pybullet 3.2 s.

Unscrewing (measured with tests/test_screw_task.py's short unscrew config, bolt_turns 0.75)
    Seeds 0-2, CPU time on 2 shared cores. pybullet: seat force after the tightening
    7.4-8.0 N, Coulomb breakaway estimate 0.015-0.019 N m, estimated M_z at its largest
    around the breakaway 0.045-0.091 N m (0.090 N m without a screw: the estimate's error
    while the wrist starts to turn); rise 0.70-0.71 mm per revolution (pitch 0.75 mm;
    long_bolt 0.65 mm), released at 5.71 s, final tip 4.6 mm above the surface; CPU per
    trial 7.0-7.2 s (14.4 s for the first, with the warm-up), long_bolt 11.7 s, no_screw
    1.9 s. MuJoCo: seat force 842 N, Coulomb estimate 1.6-2.2 N m, M_z peak 0.13-0.14 N m
    (0.09 N m without a screw; 0.27 N m with friction 0.91 on seat and thread, loose at
    the same time); rise 0.71-0.72 mm per revolution (long_bolt 0.66 mm), final tip
    4.6-4.7 mm above the surface; CPU 3.7-4.6 s, long_bolt 4.5 s, no_screw 2.2 s.

Source
    TPEM paper's screwing experiment (Franka Emika, stainless screw, counter-clockwise
    search for the thread start, then tightening; 85 % of the threads found on the
    first revolution). M7 x 0.75 fine thread: ISO 261 lists 0.75 and 1 mm pitches for
    M7 (thread geometry here simplified, see Physics model). Head 11 mm x 4 mm: an
    estimate (between ISO 4762 M6 and M8 socket heads). Stainless steel density about
    7900-8000 kg/m^3 (AISI 304). Dry stainless-on-stainless friction 0.3-0.5,
    lightly oiled threads about 0.15-0.3: the default 0.3 is an estimate. Wrist range:
    the Panda's joint 7 moves within +-2.9671 rad (pybullet_data URDF), at most
    2.61 rad/s.
"""
from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from framework.control import CartesianImpedance, Skill, Target, reach, rollout, skill_meta, trial_signals
from framework.errors import ConfigError
from framework.geometry import Q_DOWN, min_jerk, quat_about_z, quat_mul, quat_to_matrix
from framework.interfaces import Backend, Robot, Task
from framework.params import in_range, integer_at_least, non_negative, one_of, positive
from framework.trial import UNACHIEVED, Trial
from plugins.tasks import thread
from plugins.tasks.motion import SKILL_RULES, check_friction_spread, optional_point, sample_friction, sample_offset

_STAINLESS_DENSITY = 8000.0  # kg/m^3, AISI 304 (7900-8000)
#: margin (rad) between a sampled thread start and the edge of the tooth straddling it
_EDGE_MARGIN = 0.3
#: margin (rad) between the sampled thread start and the touch-down angle
_TOUCH_MARGIN = 0.35
#: unscrewing: time (s) the robot stands with the seated screw in its closed gripper
_GRASP_TIME = 0.2
#: unscrewing, before the recording: the tightening's unloading time (s), the hand's angle
#: before it (rad, counter-clockwise of ``wrist_cw``), the tooth's axial play it takes up
#: (m) and its speed (rad/s)
_TIGHTEN_DOWN, _TIGHTEN_START, _TIGHTEN_PLAY = 0.15, 1.2, 3e-5
_TIGHTEN_SPEED = 1.0


class _Seg:
    """One piece of the set-point plan: hand angle psi (rad about z_S) and tip depth z
    (m along z_S) move from their start to their end values in T seconds."""

    __slots__ = ("name", "T", "psi0", "psi1", "z0", "z1", "psi_prof", "z_prof", "event", "t0", "v0", "z_T", "z_ff")

    def __init__(self, name, T, psi0, psi1, z0, z1, psi_prof="min_jerk", z_prof="min_jerk", event=None, v0=0.0,
                 z_T=None, z_ff=True):
        self.name, self.T = name, float(T)
        self.z_T = self.T if z_T is None else float(z_T)  # duration of the depth move
        self.psi0, self.psi1, self.z0, self.z1 = psi0, psi1, z0, z1
        self.psi_prof, self.z_prof, self.event, self.v0 = psi_prof, z_prof, event, v0
        self.t0 = 0.0
        self.z_ff = z_ff  # feed the depth rate forward (False: the set-point moves, the hand is not driven)


def _profile(kind: str, s: float, T: float, ramp: float, v0: float = 0.0) -> tuple[float, float]:
    """(fraction of the move, its rate 1/s) at time s (s) into a move of T seconds:
    ``min_jerk``; ``linear``; ``trapezoid`` (constant rate between ``ramp``-long linear
    speed ramps); ``stop`` is handled by the caller."""
    if T <= 0:
        return 1.0, 0.0
    u = min(max(s / T, 0.0), 1.0)
    if kind == "min_jerk":
        return min_jerk(u), (30 * u * u * (1 - u) ** 2) / T if 0 < u < 1 else 0.0
    if kind == "linear":
        return u, (1.0 / T if 0 <= s < T else 0.0)
    # trapezoid: peak rate r with ramps of length a: T = 1/r + a
    a = min(ramp, T / 2)
    r = 1.0 / (T - a)
    if s <= 0:
        return 0.0, 0.0
    if s < a:
        return 0.5 * r * s * s / a, r * s / a
    if s < T - a:
        return r * (s - a / 2), r
    if s < T:
        d = T - s
        return 1.0 - 0.5 * r * d * d / a, r * d / a
    return 1.0, 0.0


class _ScrewSkill(Skill):
    """The robot's program: a generator of set-point segments (``program``) for the hand
    angle psi about z_S and the tip depth z along z_S, with their rates fed forward and
    the wrist joint's posture following psi. After every step it senses (encoders and
    kinematics) the TCP depth and hand angle; a sudden sinking during a search stroke is
    the thread start found, sent to the program as "engaged"."""

    def __init__(self, task: "ScrewTask", robot, S, q0, times, depths, sim, screw, grip, hole_true):
        self.task, self.sim, self.screw, self.grip, self.hole_true = task, sim, screw, grip, hole_true
        self.S, self.ez = S, quat_to_matrix(S[3:])[:, 2].copy()
        self.R_SB = quat_to_matrix(S[3:]).T
        self.stickout = task.grasp_offset + task.head_height / 2 + task.length  # TCP to tip
        self.t_insert, self.t_hold = times
        self.z_gap, self.z_push = depths
        self.Kz = float(robot.cart_stiffness_trans)
        self.n_insert = int(round(self.t_insert / sim.timestep))
        self.q0, self.q_null = q0, q0.copy()
        # the program's view of the set-point and of what it senses
        self.psi, self.z, self.dpsi, self.depth = task.wrist_cw, -task.start_gap, 0.0, -task.start_gap
        self.psi_meas, self.now, self.engaged = task.wrist_cw, 0.0, False
        self.marks = {}
        self.i_turn = None
        self.gen, self.seg, self.z_cmd, self.pose = self.program(), None, None, None
        self.armed, self.d_min, self.f_base = False, np.inf, 0.0
        self.engage_t = self.turned_at_engage = self.screw_angle = None
        self.tip_depth = []  # true screw tip depth below the surface per recorded step, m
        self.screw_rot = 0.0  # screw's unwrapped rotation about z_S since the search began, rad
        self.psi_stand, self.z_stand = task.wrist_cw, -task.start_gap  # the standstill's set-point

    @property
    def phases(self):
        m = self.marks
        return [["insert", 0.0], ["search", m["search"]], ["tighten", m["tighten"]], ["hold", m["hold"]]]

    def tcp_target(self, psi, z_tip):
        """(TCP position m, orientation) in B for the hand angle psi and tip depth z_tip."""
        pos = self.S[:3] + self.ez * (z_tip - self.stickout)
        return pos, quat_mul(Q_DOWN, quat_about_z(psi))

    def regrasp(self, psi_to, pull=None):
        """Unload, open, turn the hand back to ``psi_to``, settle, close and load again:
        push to ``z_push``, or (``pull`` N) set the depth set-point ``pull / Kz`` above
        the hand (unscrewing)."""
        task = self.task
        yield _Seg("unload", task.unload_time, self.psi, self.psi, self.z, self.depth, z_prof="linear", z_ff=False)
        yield _Seg("return", task.regrasp_time, self.psi, psi_to, self.z, self.z, event="release")
        # let the hand settle on its set-point before closing, so the grasp height holds
        yield _Seg("settle", 0.2, psi_to, psi_to, self.z, self.z)
        z_load = self.z_push if pull is None else self.depth - pull / self.Kz
        yield _Seg("load", task.unload_time, psi_to, psi_to, self.z, z_load, z_prof="linear", event="grasp")

    def program(self):
        """Set-point segments; sent "engaged" when the drop is detected during a search
        stroke, else None when a segment ends."""
        task, z_push = self.task, self.z_push
        A = task._search_stroke()
        yield _Seg("insert", self.t_insert, task.wrist_cw, task.wrist_cw, -task.start_gap, self.z_gap)
        self.marks["search"] = self.now
        turned, first, overrun = 0.0, True, 0.0
        while True:
            todo = min(A, 2 * math.pi * task.max_search_turns - turned)
            T = todo / task.search_speed + task.speed_ramp
            seg = _Seg("search", T, self.psi, self.psi - todo, self.z, z_push, psi_prof="trapezoid",
                       z_prof="linear" if first else "min_jerk", z_T=task.load_time if first else None)
            got = yield seg
            turned += todo if got is None else (seg.psi0 - self.psi)
            first = False
            if got == "engaged":
                self.marks["tighten"] = self.now
                psi_detect = self.psi_meas
                yield _Seg("stop", task.stop_time, self.psi, None, self.z, z_push, psi_prof="stop",
                           z_prof="linear", v0=self.dpsi)
                # the screw turned on past the thread start while the hand stopped
                overrun = max(0.0, psi_detect - self.psi_meas)
                break
            if turned >= 2 * math.pi * task.max_search_turns - 1e-9:
                self.marks["tighten"] = self.now
                break
            yield from self.regrasp(task.wrist_cw)
        if abs(self.psi - task.wrist_ccw) > 0.05:
            yield from self.regrasp(task.wrist_ccw)
        turn = 2 * math.pi * task.engaged_turns + task.tighten_overshoot + overrun
        yield _Seg("tighten", turn / task.tighten_speed + task.speed_ramp, self.psi, self.psi + turn,
                   self.z, z_push, psi_prof="trapezoid", z_prof="min_jerk")
        self.marks["hold"] = self.now
        yield _Seg("hold", self.t_hold, self.psi, self.psi, self.z, self.z)

    def _begin(self, seg, t):
        seg.t0 = t
        if seg.event == "release" and self.grip is not None:
            self.sim.release(self.grip)
            self.grip = None
        elif seg.event == "grasp" and self.screw is not None:
            self.grip = self.sim.attach_to_ee(self.screw)
        if seg.name == "search":
            self.armed, self.d_min = False, np.inf
        elif seg.name == "tighten":
            self.i_turn = len(self.tip_depth)  # recorded step at which the tightening turn begins

    def _segment_setpoint(self, t):
        """(psi rad, z m, their rates) of the current segment at t (s)."""
        seg, ramp = self.seg, self.task.speed_ramp
        s = t - seg.t0
        if seg.psi_prof == "stop":
            u = min(s, seg.T)
            psi = seg.psi0 + seg.v0 * (u - u * u / (2 * seg.T))
            dpsi = seg.v0 * (1 - u / seg.T)
        else:
            f, fr = _profile(seg.psi_prof, s, seg.T, ramp)
            psi = seg.psi0 + (seg.psi1 - seg.psi0) * f
            dpsi = (seg.psi1 - seg.psi0) * fr
        f, fr = _profile(seg.z_prof, s, seg.z_T, ramp)
        return psi, seg.z0 + (seg.z1 - seg.z0) * f, dpsi, (seg.z1 - seg.z0) * fr * seg.z_ff

    def command(self, k, t, state):
        if t >= 0:
            if self.seg is None or t - self.seg.t0 >= self.seg.T - 1e-12:
                self.now = t
                try:
                    self.seg = self.gen.send(None) if self.seg is not None else next(self.gen)
                except StopIteration:
                    return None
                self._begin(self.seg, t)
            psi, z, dpsi, dz = self._segment_setpoint(t)
            self.psi, self.z, self.dpsi = psi, z, dpsi
        else:
            psi, z, dpsi, dz = self.psi_stand, self.z_stand, 0.0, 0.0
        self.z_cmd, self.pose = z, state.pose
        target_pos, q_des = self.tcp_target(psi, z)
        self.q_null[-1] = self.q0[-1] + (psi - self.psi_stand)  # the wrist joint turns the screw
        return Target(target_pos, q_des, np.concatenate((self.ez * dz, self.ez * dpsi)), self.q_null)

    def observe(self, k, t):
        # -- what the program senses: TCP depth and hand angle (encoders, kinematics)
        pose, dt = self.pose, self.sim.timestep
        depth = float((pose[:3] - self.S[:3]) @ self.ez) + self.stickout
        self.depth = depth
        R_SE = self.R_SB @ quat_to_matrix(pose[3:])
        self.psi_meas = thread.unwrap(self.psi_meas, thread.angle_about_z(R_SE))
        if self.screw is not None and t >= 0:
            self._track_screw()
        if int(round(t / dt)) + 1 == self.n_insert:
            self.f_base = self.Kz * (self.z_cmd - depth)
        self._detect(t, depth)

    def _detect(self, t, depth):
        """The search's drop detection (after the step at t, the TCP at ``depth``)."""
        dt = self.sim.timestep
        if self.seg is not None and self.seg.name == "search" and not self.engaged:
            if not self.armed and self.Kz * (self.z_cmd - depth) - self.f_base > self.task.detect_force:
                self.armed, self.d_min = True, depth
            if self.armed:
                self.d_min = min(self.d_min, depth)
                if depth - self.d_min > self.task.detect_drop * self.task.pitch:
                    self.engaged = True
                    self.engage_t = t + dt
                    self.turned_at_engage = self.screw_rot
                    self.now = t + dt
                    self.seg = self.gen.send("engaged")
                    self.seg.t0 = t + dt

    def _track_screw(self):
        """The simulation's truth about the screw (meta only): its tip depth and turns."""
        sp = self.sim.body_pose(self.screw)
        a = thread.angle_about_z(self.R_SB @ quat_to_matrix(sp[3:]))
        if self.screw_angle is None:
            self.screw_angle = a
        self.tip_depth.append(float((sp[:3] - self.hole_true) @ self.ez) + self.task.head_height / 2 + self.task.length)
        new = thread.unwrap(self.screw_angle, a)
        if self.seg.name not in ("insert", "approach"):
            self.screw_rot += new - self.screw_angle
        self.screw_angle = new


class _UnscrewSkill(_ScrewSkill):
    """The unscrewing program (``operation: unscrew``). Before the recording the screw,
    seated and held, is tightened (angle-controlled: the tooth's play plus
    ``tighten_overshoot``) and the torque taken off. Then: ``grasp`` (stand), a light
    pull (``pull_force``), ``breakaway``: a slow counter-clockwise turn of
    2 ``loose_angle``; once the hand has turned ``loose_angle`` the screw is loose
    (phase ``turn_out``): strokes at ``unscrew_speed`` to the wrist's counter-clockwise
    end with regrasps between them, the depth set-point rising with the thread's lead.
    The robot watches the pull's spring stretch: the tooth passing the thread start lets
    the pulled screw jump up ("free": stop, ``lift`` the screw out). The turn gives up
    after ``bolt_turns + 0.5`` revolutions and lifts."""

    def __init__(self, task, robot, S, q0, times, z_seat, pull, sim, screw, grip, seat, hole_true):
        super().__init__(task, robot, S, q0, times, (z_seat, z_seat), sim, screw, grip, hole_true)
        self.z_seat, self.pull, self.seat = z_seat, pull, seat
        self.z = self.depth = self.z_stand = z_seat
        self.psi = self.psi_meas = self.psi_hold = self.psi_stand = task.wrist_cw - _TIGHTEN_START
        self.Krot = float(robot.cart_stiffness_rot)
        self.t_first = self.tightened_angle = self.psi_grasp = None
        self.loose = self.freed = False
        self.turn_t0 = self.loose_t = self.free_t = None
        self.s_max = 0.0
        self.rot_hist, self.held_turn = [], []  # screw_rot per recorded step; held in a turn stroke
        self.seat_force0 = None  # the seat's normal force on the head at t = 0, N

    @property
    def phases(self):
        m = self.marks
        return [["grasp", 0.0], ["breakaway", m["breakaway"]], ["turn_out", m["turn_out"]], ["lift", m["lift"]]]

    def command(self, k, t, state):
        if t >= 0:
            return super().command(k, t, state)
        # before the recording: the tightening, then the set-point stays where the hand
        # stands (the robot's standstill and calibration)
        if self.t_first is None:
            self.t_first = t
        tau, task = t - self.t_first, self.task
        turn = 2 * math.pi * _TIGHTEN_PLAY / task.pitch + task.tighten_overshoot
        T1 = turn / _TIGHTEN_SPEED + task.speed_ramp
        dpsi = 0.0
        if tau < T1:
            f, fr = _profile("trapezoid", tau, T1, task.speed_ramp)
            self.psi_hold, dpsi = self.psi_stand + turn * f, turn * fr
            self.psi_tight = self.psi_hold
        elif tau < T1 + _TIGHTEN_DOWN:  # the torque comes off: the set-point to the hand
            u = (tau - T1) / _TIGHTEN_DOWN
            self.psi_hold = self.psi_tight + (self.psi_meas - self.psi_tight) * u
        elif self.tightened_angle is None:
            self.tightened_angle = self.psi_meas - self.psi_stand
        self.z_cmd, self.pose = self.z_stand, state.pose
        target_pos, q_des = self.tcp_target(self.psi_hold, self.z_stand)
        self.q_null[-1] = self.q0[-1] + (self.psi_hold - self.psi_stand)
        return Target(target_pos, q_des, np.concatenate((np.zeros(3), self.ez * dpsi)), self.q_null)

    def program(self):
        task, p = self.task, self.task.pitch
        psi0, zs = self.psi_hold, self.z_seat
        yield _Seg("grasp", self.t_insert, psi0, psi0, zs, zs)
        self.marks["breakaway"] = self.now
        # the pull on top of the force the hand exerted while standing (f_base)
        pull = self.pull - self.f_base
        yield _Seg("load", task.unload_time, psi0, psi0, self.z, self.depth - pull / self.Kz, z_prof="linear")
        max_turn = 2 * math.pi * (task.bolt_turns + 0.5)
        self.psi_grasp = self.psi_meas
        b = 2 * task.loose_angle
        yield _Seg("break", b / task.breakaway_speed + task.speed_ramp, self.psi, self.psi - b, self.z,
                   self.z - p * b / (2 * math.pi), psi_prof="trapezoid", z_prof="trapezoid")
        turned = b
        # the first stroke to the wrist's counter-clockwise end, then full strokes
        A = self.psi - (task.wrist_ccw + 0.5 * task.unscrew_speed * task.stop_time)
        while True:
            todo = min(A, max_turn - turned)
            A = task._search_stroke()
            T = todo / task.unscrew_speed + task.speed_ramp
            # the depth set-point rises with the thread's lead: the pull stays as loaded
            got = yield _Seg("turn", T, self.psi, self.psi - todo, self.z, self.z - p * todo / (2 * math.pi),
                             psi_prof="trapezoid", z_prof="trapezoid")
            if got == "free":
                yield _Seg("stop", task.stop_time, self.psi, None, self.z, self.z, psi_prof="stop", z_prof="linear",
                           v0=self.dpsi)
                break
            turned += todo
            if turned >= max_turn - 1e-9:
                break
            yield from self.regrasp(task.wrist_cw, pull=pull)
        self.marks.setdefault("turn_out", self.now)
        self.marks["lift"] = self.now
        yield _Seg("lift", task.lift_time, self.psi, self.psi, self.z, self.z - task.lift_height)
        yield _Seg("hold", self.t_hold, self.psi, self.psi, self.z, self.z)

    def _begin(self, seg, t):
        super()._begin(seg, t)
        if seg.name == "break":
            self.turn_t0 = t
        elif seg.name == "turn":
            self.armed, self.s_max = False, 0.0

    def _detect(self, t, depth):
        seg, task, dt = self.seg, self.task, self.sim.timestep
        if self.screw is not None and self.seat_force0 is None and t >= 0:
            self.seat_force0 = self.sim.contact_force(self.screw, self.seat)
        if seg is None or seg.name not in ("break", "turn"):
            return
        if not self.loose:
            if self.psi_grasp - self.psi_meas > task.loose_angle:
                self.loose, self.loose_t = True, t + dt
                self.marks["turn_out"] = t + dt
            return
        if self.freed or seg.name != "turn":
            return
        # the pull's stretch of the impedance spring (N, beyond the standstill's)
        stretch = self.Kz * (depth - self.z_cmd) + self.f_base
        if not self.armed and stretch > task.detect_force:
            self.armed, self.s_max = True, stretch
        if self.armed:
            self.s_max = max(self.s_max, stretch)
            if self.s_max - stretch > task.detect_drop * task.pitch * self.Kz:
                self.freed, self.free_t = True, t + dt
                self.now = t + dt
                self.seg = self.gen.send("free")
                self._begin(self.seg, t + dt)

    def _track_screw(self):
        super()._track_screw()
        self.rot_hist.append(self.screw_rot)
        self.held_turn.append(self.seg.name == "turn" and self.loose and not self.freed)


def _wrist_speed(v) -> str | None:
    """Rule of a wrist turning speed: in (0, 2.61] rad/s (the Franka's last joint)."""
    return None if isinstance(v, (int, float)) and 0 < v <= 2.61 else "a number in (0, 2.61] rad/s"


class ScrewTask(Task):
    __doc__ = __doc__

    plugin_name: ClassVar[str] = "screw"
    #: 1: the shared controller adds the velocity feed-forward after the damping term (the
    #: trials differ from version 0 by rounding: final tip depth by about 3 micrometres)
    #: 2: the compiled controller and pybullet's F/T and tactile reads (rounding), Drake's
    #: F/T reading of the step just taken
    #: 3: the bore is entered through a countersink (``countersink``); meta ``final_advance``
    #: counts from just before the tightening turn (after the regrasps); pybullet's grasp
    #: solver settings (non-contact ERP 1, >= 50 iterations)
    #: 4: the regrasp's unload moves the set-point without feeding its rate forward (the
    #: feed-forward drove the hand up once the push had gone and lifted the screw about
    #: 0.6 mm off the thread before the grasp opened; pybullet trials: engagement within
    #: 0.02 s, final tip depth within 0.04 mm of version 3)
    #: 5: ``solver_iterations`` 300 (was 80: the held screw strayed up to 0.11 mm)
    version: ClassVar[int] = 5
    #: the outcomes of ``operation: screw_in``; an instance with ``operation: unscrew`` has
    #: ``UNSCREW_OUTCOMES`` as its ``outcomes``
    outcomes: ClassVar[tuple[str, ...]] = ("success_first_turn", "success_second_turn", "no_thread", "no_screw")
    UNSCREW_OUTCOMES: ClassVar[tuple[str, ...]] = ("success_unscrewed", "long_bolt", "no_screw")
    #: the wrist range, regrasp and speeds are the Panda's (joint 7 turns the screw)
    robots: ClassVar[tuple[str, ...]] = ("franka",)
    needs: ClassVar[tuple[str, ...]] = ("gripper",)
    backends: ClassVar[tuple[str, ...]] = ("pybullet", "mujoco")
    signals: ClassVar[tuple[str, ...]] = ("q", "dq", "pose_B_E", "wrench_B", "wrench_S")

    param_rules = {
        **SKILL_RULES,
        "diameter": positive,
        "pitch": lambda v: None if isinstance(v, (int, float)) and 0 < v < 1e-3 else "a number in (0, 0.001) m (below 1 mm)",
        "length": positive,
        "thread_length": positive,
        "head_diameter": positive,
        "head_height": positive,
        "thread_depth": positive,
        "clearance": positive,
        "countersink": non_negative,
        "ridge_thickness": positive,
        "tooth_thickness": positive,
        "tooth_width": positive,
        "engaged_turns": positive,
        "grasp_offset": non_negative,
        "n_segments": integer_at_least(12),
        "hole_position": optional_point(),
        "hole_offset_std": non_negative,
        "hole_offset_max": non_negative,
        "seat_stiffness": positive,
        "seat_damping": non_negative,
        "start_gap": non_negative,
        "search_gap": positive,
        "insert_time": positive,
        "load_time": positive,
        "search_speed": _wrist_speed,
        "tighten_speed": _wrist_speed,
        "speed_ramp": positive,
        "wrist_cw": lambda v: None if isinstance(v, (int, float)) and -3.7 < v < 2.15 else "a number in (-3.7, 2.15) rad",
        "wrist_ccw": lambda v: None if isinstance(v, (int, float)) and -3.7 < v < 2.15 else "a number in (-3.7, 2.15) rad",
        "regrasp_time": positive,
        "unload_time": positive,
        "stop_time": positive,
        "max_search_turns": lambda v: None if isinstance(v, (int, float)) and 1.2 <= v <= 3 else "a number in [1.2, 3]",
        "tighten_overshoot": non_negative,
        "detect_force": positive,
        "detect_drop": in_range(0.1, 0.9),
        "timing_jitter": in_range(0.0, 0.3),
        "solver_iterations": integer_at_least(1),
        "operation": one_of("screw_in", "unscrew"),
        "bolt_turns": in_range(0.5, 3.0),
        "breakaway_speed": _wrist_speed,
        "unscrew_speed": _wrist_speed,
        "pull_force": positive,
        "loose_angle": in_range(0.01, 1.0),
        "lift_height": positive,
        "lift_time": positive,
    }

    def __init__(self, diameter: float = 0.007, pitch: float = 0.00075, length: float = 0.012,
                 thread_length: float = 0.0026, head_diameter: float = 0.011, head_height: float = 0.004,
                 thread_depth: float = 0.0005, clearance: float = 1e-4, countersink: float = 5e-4,
                 ridge_thickness: float = 3e-4,
                 tooth_thickness: float = 3.9e-4, tooth_width: float = 0.001, engaged_turns: float = 0.6,
                 grasp_offset: float = 0.012, n_segments: int = 36, hole_position: tuple | None = None,
                 hole_offset_std: float = 3e-5, hole_offset_max: float = 8e-5, friction: float = 0.3,
                 friction_spread: float = 0.05, seat_stiffness: float = 5e6, seat_damping: float = 1e3,
                 push_force: float = 15.0, start_gap: float = 0.002, search_gap: float = 0.0055,
                 settle_time: float = 0.3, insert_time: float = 0.8, load_time: float = 1.35,
                 search_speed: float = 2.5, tighten_speed: float = 1.5, speed_ramp: float = 0.2, wrist_cw: float = 1.9,
                 wrist_ccw: float = -3.5, regrasp_time: float = 2.0, unload_time: float = 0.15, stop_time: float = 0.3,
                 max_search_turns: float = 1.5, tighten_overshoot: float = 0.7, detect_force: float = 1.0,
                 detect_drop: float = 0.5, hold_time: float = 0.4, timing_jitter: float = 0.05,
                 solver_iterations: int = 300, operation: str = "screw_in", bolt_turns: float = 1.5,
                 breakaway_speed: float = 0.5, unscrew_speed: float = 2.5, pull_force: float = 3.0,
                 loose_angle: float = 0.1, lift_height: float = 0.015, lift_time: float = 0.8):
        self._store_params(locals())
        if operation == "unscrew":
            self.outcomes = self.UNSCREW_OUTCOMES

    def _validate_extra(self) -> None:
        p = self.pitch
        if self.tooth_thickness + 2e-5 > p - self.ridge_thickness:
            raise ConfigError(f"screw: tooth_thickness={self.tooth_thickness!r} must be at least 0.02 mm below the "
                              f"groove (pitch - ridge_thickness = {p - self.ridge_thickness:.2e} m)")
        if self.operation == "unscrew":
            self._validate_unscrew()
            return
        if self.thread_length < p * (self.engaged_turns + 1) + self.tooth_thickness + 3e-4:
            raise ConfigError("screw: thread_length must exceed pitch * (engaged_turns + 1) + tooth_thickness + 0.3 mm "
                              "(the unthreaded shank must stay above the thread when seated)")
        self._validate_geometry()
        need = 2 * math.pi * self.engaged_turns + self.tighten_overshoot + self.stop_time * self.search_speed
        if need > self.wrist_cw - self.wrist_ccw:
            raise ConfigError(f"screw: the tightening turn (2 pi engaged_turns + tighten_overshoot + the search's "
                              f"stopping angle = {need:.2f} rad) exceeds the wrist range {self.wrist_cw - self.wrist_ccw:.2f} rad")
        if self.touch_angle() < 2 * _EDGE_MARGIN + _TOUCH_MARGIN:
            raise ConfigError(f"screw: the search turns only {self.touch_angle():.2f} rad before the push sets in, too "
                              "little for a second-turn outcome; raise search_gap or lower load_time")
        check_friction_spread(self)

    def _validate_geometry(self) -> None:
        """The checks of the screw, hole and wrist that both operations need."""
        if self.length <= self.thread_length:
            raise ConfigError("screw: length (head underside to tip) must exceed thread_length")
        if self.thread_depth <= self.clearance:
            raise ConfigError("screw: thread_depth must exceed clearance (the tooth must overlap the ridge)")
        if self.head_diameter < self.diameter + 2e-3:
            raise ConfigError("screw: head_diameter must exceed diameter by at least 2 mm (it rests on the seat)")
        if self.wrist_cw - self.wrist_ccw < 3.0:
            raise ConfigError(f"screw: wrist_cw - wrist_ccw = {self.wrist_cw - self.wrist_ccw:.2f} rad is too small; "
                              "allowed: at least 3 rad of wrist turn per grasp")

    def _validate_unscrew(self) -> None:
        p = self.pitch
        if self.thread_length < p * (self.bolt_turns + 1) + self.tooth_thickness + 3e-4:
            raise ConfigError(f"screw: thread_length={self.thread_length!r} must exceed pitch * (bolt_turns + 1) + "
                              f"tooth_thickness + 0.3 mm = {p * (self.bolt_turns + 1) + self.tooth_thickness + 3e-4:.2e} m "
                              "(the unthreaded shank must stay above the thread when seated)")
        self._validate_geometry()
        if 2 * math.pi * _TIGHTEN_PLAY / p + self.tighten_overshoot > _TIGHTEN_START:
            raise ConfigError(f"screw: tighten_overshoot={self.tighten_overshoot!r} is too large for the unscrewing's "
                              f"tightening; allowed: at most {_TIGHTEN_START - 2 * math.pi * _TIGHTEN_PLAY / p:.2f} rad")
        if self.lift_height <= self.length:
            raise ConfigError(f"screw: lift_height={self.lift_height!r} must exceed length={self.length!r} "
                              "(the lift takes the screw out of the hole)")
        check_friction_spread(self)

    # -- geometry -------------------------------------------------------------------------
    @property
    def _r(self):
        """Radii (m): shank, core, tooth, ridge inner edge, bore wall."""
        r = self.diameter / 2
        core = r - self.thread_depth
        return r, core, r - self.clearance / 2, core + self.clearance, r + self.clearance

    def thread_start_depth(self) -> float:
        """Depth (m below the surface) of the ridge's start: the tooth drops in there, then
        ``engaged_turns`` revolutions bring the head onto the seat (unscrew: the seated
        bolt's thread reaches ``bolt_turns`` revolutions beyond it)."""
        turns = self.bolt_turns if self.operation == "unscrew" else self.engaged_turns
        return self.length - self.pitch * (1 + turns)

    def skill_frame(self, robot: Robot) -> np.ndarray:
        """Pose (7,) of S in B: believed hole centre on the surface, z into the hole."""
        where = robot.work_point if self.hole_position is None else self.hole_position
        return np.concatenate((np.asarray(where, float), Q_DOWN))

    def _search_stroke(self) -> float:
        """Hand turn (rad) of one search stroke: the wrist range less the angle the hand
        needs to stop after a detected drop."""
        return self.wrist_cw - self.wrist_ccw - 0.5 * self.search_speed * self.stop_time

    def _stroke_angle(self, s: float, speed: float, T: float) -> float:
        return _profile("trapezoid", s, T, self.speed_ramp)[0] * speed * (T - min(self.speed_ramp, T / 2))

    def touch_angle(self, stiffness: float = 2000.0) -> float:
        """Angle (rad) the hand turns in the search before the set-point brings the tip to
        the thread start's depth, for a translational impedance ``stiffness`` (N/m): a
        thread start passed earlier gives no drop."""
        z_start = self.thread_start_depth()
        z_gap, z_push = self._search_depths(self.push_force, stiffness)
        t_c = self.load_time * (z_start - z_gap) / (z_push - z_gap)
        T = self._search_stroke() / self.search_speed + self.speed_ramp
        return self._stroke_angle(t_c, self.search_speed, T)

    def _search_depths(self, push: float, stiffness: float):
        """Tip depth set-points (m): at the start of the search, and pushing with ``push``
        (N) through the impedance ``stiffness`` (N/m) on a thread half a pitch down."""
        z_start = self.thread_start_depth()
        return z_start - self.search_gap, z_start + self.pitch / 2 + push / stiffness

    # -- run ------------------------------------------------------------------------------
    def run(self, robot: Robot, backend: Backend, outcome: str, seed: int) -> Trial:
        self.check_run(robot, backend, outcome)
        if self.operation == "unscrew":
            return self._run_unscrew(robot, backend, outcome, seed)
        rng = np.random.default_rng(seed)
        off = sample_offset(rng, self.hole_offset_std, self.hole_offset_max)
        mu = sample_friction(rng, self.friction, self.friction_spread)
        jit = 1.0 + rng.uniform(-self.timing_jitter, self.timing_jitter, 3)
        push = self.push_force * jit[2]
        # angle still to turn counter-clockwise at the start of the search until the
        # tooth's centre is over the thread start
        a_touch = self.touch_angle(robot.cart_stiffness_trans)
        if outcome == "success_second_turn":
            alpha = rng.uniform(_EDGE_MARGIN, a_touch - _TOUCH_MARGIN)
        else:
            alpha = rng.uniform(a_touch + _TOUCH_MARGIN, 2 * math.pi - _EDGE_MARGIN)
        noise_seed = int(rng.integers(2**31))
        with backend.create(robot, seed=seed) as sim:
            return self._run(sim, robot, backend.plugin_name, outcome, seed, off, mu, push,
                             (self.insert_time * jit[0], self.hold_time * jit[1]), alpha, noise_seed)

    def _run(self, sim, robot, backend_name, outcome, seed, off, mu, push, times, alpha, noise_seed):
        model = sim.model
        S = self.skill_frame(robot)
        R_BS = quat_to_matrix(Q_DOWN)
        hole_true = S[:3] + R_BS @ np.array([off[0], off[1], 0.0])
        r_shank, r_core, r_tooth, r_ridge, r_wall = self._r
        p = self.pitch
        z_start = self.thread_start_depth()
        tooth_half = 0.5 * self.tooth_width / (0.5 * (r_core + r_tooth))
        beta = (alpha - self.wrist_cw) % (2 * math.pi)  # tooth angle in the gripper (thread start at x_S)
        stickout = self.grasp_offset + self.head_height / 2 + self.length  # TCP to tip
        start = np.concatenate((S[:3] + R_BS[:, 2] * (-self.start_gap - stickout),
                                quat_mul(Q_DOWN, quat_about_z(self.wrist_cw))))
        q_home = np.asarray(robot.home, float)
        q0 = reach(model, start, q_home, robot, "screw", S, "hole_position")
        sim.reset(q0)
        # the 6.5 g screw between the arm's grasp constraint and the thread: with the
        # backend's usual 20 iterations the bore's contacts yield 0.2-0.3 mm under a few
        # N and the tooth slips off the 0.35 mm thread flank (measured)
        sim.raise_solver_iterations(self.solver_iterations)

        # -- scene (S-aligned bodies at the true hole)
        body_pose = tuple(hole_true) + tuple(Q_DOWN)
        coil_turns = 1 + self.engaged_turns + (self.tighten_overshoot + 2 * tooth_half + 0.6) / (2 * math.pi)
        depth = z_start + p * (coil_turns + 1) + 1e-3
        hole = thread.hole_shapes(pitch=p, z_start=z_start, turns=coil_turns, r_ridge=r_ridge, r_wall=r_wall,
                                  ridge_thickness=self.ridge_thickness, depth=depth, countersink=self.countersink,
                                  n_seg=self.n_segments,
                                  r_contact=0.5 * (r_core + r_tooth))
        # static bodies of at most 16 shapes: the pybullet backend splits larger ones into
        # links, whose shapes land in the wrong place when the body pose is rotated
        for i in range(0, len(hole), 16):
            sim.add_body(hole[i:i + 16], body_pose, friction=mu, rgba=(0.6, 0.6, 0.65, 1))
        sim.add_body(thread.seat_shapes(r_hole=r_wall + self.countersink), body_pose, friction=mu,
                     contact_stiffness=self.seat_stiffness, contact_damping=self.seat_damping, rgba=(0.4, 0.4, 0.5, 1))
        screw = None
        grip = None
        sim.set_gripper(self.head_diameter)
        if outcome != "no_screw":
            shapes = thread.screw_shapes(head_radius=self.head_diameter / 2, head_height=self.head_height,
                                         shank_radius=r_shank, length=self.length, thread_length=self.thread_length,
                                         core_radius=r_core, tooth_radius=r_tooth, tooth_width=self.tooth_width,
                                         tooth_thickness=self.tooth_thickness, tooth_angle=beta, pitch=p,
                                         damaged=outcome == "no_thread")
            vol = (math.pi * (self.head_diameter / 2) ** 2 * self.head_height
                   + math.pi * r_shank ** 2 * (self.length - self.thread_length)
                   + math.pi * r_core ** 2 * self.thread_length)
            screw = sim.add_body(shapes, start, mass=_STAINLESS_DENSITY * vol, friction=1.0, rgba=(0.8, 0.8, 0.85, 1))
            grip = sim.attach_to_ee(screw, (0.0, 0.0, self.grasp_offset, 0.0, 0.0, 0.0, 1.0))

        z_gap, z_push = self._search_depths(push, float(robot.cart_stiffness_trans))
        skill = _ScrewSkill(self, robot, S, q0, times, (z_gap, z_push), sim, screw, grip, hole_true)
        rec = rollout(sim, robot, CartesianImpedance(robot, model, q0), skill, settle_time=self.settle_time)
        final_depth = None
        if screw is not None:
            final_depth = float((sim.body_pose(screw)[:3] - hole_true) @ R_BS[:, 2]) + self.head_height / 2 + self.length
        t_rec, signals = trial_signals(rec, robot, model, np.random.default_rng(noise_seed), S)
        meta = skill_meta(self, robot, backend_name, outcome, seed, skill.phases, model, S)
        meta.update(self._outcome_meta(skill, final_depth, off, mu, push, times, alpha, beta))
        # onsets: nominal times of the drop (no_thread) and of contact (no_screw)
        onset = None
        if outcome == "no_thread":
            onset = skill.marks["search"] + self._time_to_turn(alpha + tooth_half)
        elif outcome == "no_screw":
            onset = skill.marks["search"] + self.load_time * (z_start - z_gap) / (z_push - z_gap)
        return Trial(t=t_rec, signals=signals, label=outcome,
                     onset=None if outcome.startswith("success") else float(onset), meta=meta)

    def _outcome_meta(self, skill, final_depth, off, mu, push, times, alpha, beta) -> dict:
        """The trial's own meta keys: the sampled variations and what the screw did."""
        advance = None
        if skill.screw is not None:
            tip_depth = np.array(skill.tip_depth)
            # depth under the push just before the tightening turn (the drop, if any, and
            # the regrasps are over)
            before = float(np.median(tip_depth[skill.i_turn - 50:skill.i_turn]))
            advance = float(np.median(tip_depth[-100:]) - before)
        z_start = self.thread_start_depth()
        return {
            "hole_offset_S": [float(off[0]), float(off[1])],
            "friction": float(mu),
            "push_force": float(push),
            "timing": [float(x) for x in times],
            "thread_start_angle": float(beta),  # tooth angle about z_E, rad (thread start of the hole at x_S)
            "search_angle_to_start": float(alpha),  # rad still to turn counter-clockwise at the search start
            "touch_angle": float(self.touch_angle(float(skill.Kz))),
            "engagement_time": None if skill.engage_t is None else float(skill.engage_t),
            "turns_to_engage": None if skill.turned_at_engage is None else float(-skill.turned_at_engage / (2 * math.pi)),
            "screw_turns": None if skill.screw is None else float(skill.screw_rot / (2 * math.pi)),
            "final_advance": advance,  # m the screw tip went deeper from just before the tightening turn to the end
            "final_tip_depth": final_depth,
            "thread_start_depth": float(z_start),
            # physically in the thread: the tip ended more than a pitch below its start
            "engaged": None if final_depth is None else bool(final_depth > z_start + self.pitch),
        }

    def _time_to_turn(self, angle: float) -> float:
        """Time (s from the start of the search) at which the nominal search has turned the
        hand by ``angle`` (rad, counter-clockwise), regrasps included."""
        A = self._search_stroke()
        t = 0.0
        while angle > A:
            t += A / self.search_speed + self.speed_ramp + 2 * self.unload_time + self.regrasp_time
            angle -= A
        T = A / self.search_speed + self.speed_ramp
        ss = np.linspace(0.0, T, 4001)
        rot = np.array([self._stroke_angle(s, self.search_speed, T) for s in ss])
        return t + float(ss[min(np.searchsorted(rot, angle), len(ss) - 1)])

    # -- unscrewing ---------------------------------------------------------------------
    def breakaway_torque(self, preload: float, friction: float) -> float:
        """Coulomb estimate (N m) of the counter-clockwise torque that breaks a screw
        loose that ``preload`` (N) clamps: ``friction`` times the preload at the mean
        radius of the head's annulus on the seat and at the thread's contact radius,
        less the lead's share ``preload * pitch / 2 pi``: a figure beside the measured
        peak (``preload`` from the engine's seat force)."""
        r_shank, r_core, r_tooth, r_ridge, r_wall = self._r
        a, b = r_wall + self.countersink + 1e-4, self.head_diameter / 2
        r_seat = 2.0 / 3.0 * (b ** 3 - a ** 3) / (b ** 2 - a ** 2)
        r_thread = 0.5 * (r_core + r_tooth)
        return preload * (friction * (r_seat + r_thread) - self.pitch / (2 * math.pi))

    def _run_unscrew(self, robot, backend, outcome, seed) -> Trial:
        rng = np.random.default_rng(seed)
        off = sample_offset(rng, self.hole_offset_std, self.hole_offset_max)
        mu = sample_friction(rng, self.friction, self.friction_spread)
        jit = 1.0 + rng.uniform(-self.timing_jitter, self.timing_jitter, 2)
        noise_seed = int(rng.integers(2**31))
        with backend.create(robot, seed=seed) as sim:
            return self._unscrew(sim, robot, backend.plugin_name, outcome, seed, off, mu,
                                 (_GRASP_TIME * jit[0], self.hold_time * jit[1]), noise_seed)

    def _unscrew(self, sim, robot, backend_name, outcome, seed, off, mu, times, noise_seed):
        model = sim.model
        S = self.skill_frame(robot)
        R_BS = quat_to_matrix(Q_DOWN)
        ez = R_BS[:, 2]
        hole_true = S[:3] + R_BS @ np.array([off[0], off[1], 0.0])
        r_shank, r_core, r_tooth, r_ridge, r_wall = self._r
        p, tt, rt = self.pitch, self.tooth_thickness, self.ridge_thickness
        z_start = self.thread_start_depth()
        tooth_half = 0.5 * self.tooth_width / (0.5 * (r_core + r_tooth))
        # long_bolt: one revolution more of thread than the robot believes (a longer bolt
        # in the same hole: the tip and the thread reach a pitch deeper)
        extra = p if outcome == "long_bolt" else 0.0
        length, thread_length = self.length + extra, self.thread_length + extra
        # placed with the head on the seat and the tooth's upper face _TIGHTEN_PLAY below
        # the lower face of the coil above it; the tightening takes the play up and
        # presses the head into the compliant seat (the preload)
        phi_t = 2 * math.pi * (length - tt - rt - _TIGHTEN_PLAY - z_start) / p  # helix angle of that coil, rad
        stickout = self.grasp_offset + self.head_height / 2 + self.length
        z_seat = self.length  # the tip depth the robot believes: head on the seat
        start = np.concatenate((S[:3] + ez * (z_seat - stickout),
                                quat_mul(Q_DOWN, quat_about_z(self.wrist_cw - _TIGHTEN_START))))
        q0 = reach(model, start, np.asarray(robot.home, float), robot, "screw", S, "hole_position")
        sim.reset(q0)
        sim.raise_solver_iterations(self.solver_iterations)

        body_pose = tuple(hole_true) + tuple(Q_DOWN)
        coil_turns = 1 + self.bolt_turns + extra / p + (2 * tooth_half + 0.6) / (2 * math.pi)
        depth = z_start + p * (coil_turns + 1) + 1e-3
        hole = thread.hole_shapes(pitch=p, z_start=z_start, turns=coil_turns, r_ridge=r_ridge, r_wall=r_wall,
                                  ridge_thickness=rt, depth=depth, countersink=self.countersink,
                                  n_seg=self.n_segments, r_contact=0.5 * (r_core + r_tooth))
        for i in range(0, len(hole), 16):
            sim.add_body(hole[i:i + 16], body_pose, friction=mu, rgba=(0.6, 0.6, 0.65, 1))
        seat = sim.add_body(thread.seat_shapes(r_hole=r_wall + self.countersink), body_pose, friction=mu,
                            contact_stiffness=self.seat_stiffness, contact_damping=self.seat_damping,
                            rgba=(0.4, 0.4, 0.5, 1))
        sim.set_gripper(self.head_diameter)
        screw = grip = None
        if outcome != "no_screw":
            shapes = thread.screw_shapes(head_radius=self.head_diameter / 2, head_height=self.head_height,
                                         shank_radius=r_shank, length=length, thread_length=thread_length,
                                         core_radius=r_core, tooth_radius=r_tooth, tooth_width=self.tooth_width,
                                         tooth_thickness=tt, tooth_angle=phi_t % (2 * math.pi), pitch=p)
            vol = (math.pi * (self.head_diameter / 2) ** 2 * self.head_height
                   + math.pi * r_shank ** 2 * (length - thread_length) + math.pi * r_core ** 2 * thread_length)
            pose = tuple(hole_true - ez * self.head_height / 2) + tuple(Q_DOWN)
            screw = sim.add_body(shapes, pose, mass=_STAINLESS_DENSITY * vol, friction=1.0, rgba=(0.8, 0.8, 0.85, 1))
            # held where it sits (the gripper has closed on the head): the weld puts the
            # arm's mass behind the screw, so that the contacts keep the tightening's
            # preload (a free 6.5 g screw squeezed between the seat and the thread lets it
            # go within a step on pybullet, measured)
            grip = sim.attach_to_ee(screw)

        skill = _UnscrewSkill(self, robot, S, q0, times, z_seat, float(self.pull_force), sim, screw, grip, seat,
                              hole_true)
        rec = rollout(sim, robot, CartesianImpedance(robot, model, q0), skill,
                      settle_time=self.settle_time + self._tighten_time())
        final_depth = None
        if screw is not None:
            final_depth = float((sim.body_pose(screw)[:3] - hole_true) @ ez) + self.head_height / 2 + length
        t_rec, signals = trial_signals(rec, robot, model, np.random.default_rng(noise_seed), S)
        meta = skill_meta(self, robot, backend_name, outcome, seed, skill.phases, model, S)
        meta.update(self._unscrew_meta(skill, t_rec, signals, final_depth, off, mu, times, z_start, length))
        label, onset, why = outcome, None, None
        out = final_depth is not None and final_depth < 0.0
        if outcome == "success_unscrewed":
            if not (skill.freed and out):
                why = f"the screw did not come out (released from the thread: {skill.freed}, out: {out})"
        elif outcome == "long_bolt":
            if skill.freed or out or final_depth <= z_start:
                why = f"the long bolt left the thread (released: {skill.freed}, final tip depth {final_depth:.4f} m)"
            else:
                # when the bolt the robot believes in would have left the thread: its tooth
                # past the thread start, nominally
                onset = skill.marks["lift"]
        else:  # no_screw: the turn meets no resistance from its start
            onset = skill.turn_t0
        if why is not None:
            label, onset = UNACHIEVED, None
            meta["requested"], meta["unachieved"] = outcome, why
        return Trial(t=t_rec, signals=signals, label=label, onset=None if onset is None else float(onset), meta=meta)

    def _tighten_time(self) -> float:
        """Duration (s) of the tightening before an unscrewing trial."""
        turn = 2 * math.pi * _TIGHTEN_PLAY / self.pitch + self.tighten_overshoot
        return turn / _TIGHTEN_SPEED + self.speed_ramp + _TIGHTEN_DOWN

    def _unscrew_meta(self, skill, t_rec, signals, final_depth, off, mu, times, z_start, length) -> dict:
        """The unscrewing trial's own meta keys: the sampled variations and what the screw did."""
        rise = None
        if skill.screw is not None:
            held = np.array(skill.held_turn, bool)
            if held.sum() > 200:
                rot = np.array(skill.rot_hist)[held]
                tip = np.array(skill.tip_depth)[held]
                if np.ptp(rot) > 1.0:
                    # the tip's rise (m) per counter-clockwise revolution while held and pulled
                    rise = float(np.polyfit(-rot / (2 * math.pi), -tip, 1)[0])
        mz = signals["wrench_S"][:, 5]
        t0 = skill.turn_t0
        t1 = (skill.loose_t or t0) + 0.1
        win = (t_rec >= t0) & (t_rec <= t1)
        peak = float(mz[win][np.argmax(np.abs(mz[win]))]) if win.any() else None
        preload = skill.seat_force0
        return {
            "operation": "unscrew",
            "hole_offset_S": [float(off[0]), float(off[1])],
            "friction": float(mu),
            "timing": [float(x) for x in times],
            "tightened_angle": skill.tightened_angle,  # rad the hand turned clockwise while tightening
            "seat_force_start": None if preload is None else float(preload),  # N, the engine's, at t = 0
            "breakaway_torque_model": None if preload is None else float(self.breakaway_torque(preload, mu)),
            "breakaway_mz_peak": peak,  # N m, estimated M_z (wrench_S) at its largest around the breakaway
            "loose_time": skill.loose_t,
            "free_time": skill.free_t,  # the tooth left the thread start (the pulled screw jumped up)
            "screw_turns": None if skill.screw is None else float(skill.screw_rot / (2 * math.pi)),
            "rise_per_turn": rise,
            "final_tip_depth": final_depth,
            "thread_start_depth": float(z_start),
            "bolt_length": float(length),
            "out_of_hole": None if final_depth is None else bool(final_depth < 0.0),
        }
