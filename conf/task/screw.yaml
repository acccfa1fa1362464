_target_: plugins.tasks.screw.ScrewTask
diameter: 0.007  # m, nominal (major) diameter of the screw: M7
pitch: 0.00075  # m, thread pitch (M7 x 0.75 fine thread, ISO 261); must be below 1 mm
length: 0.012  # m, from the head's underside to the tip
thread_length: 0.0026  # m, threaded part at the tip (a thinner core); the shank above has the nominal diameter
head_diameter: 0.011  # m, diameter of the head (estimate between ISO 4762 M6 and M8)
head_height: 0.004  # m, height of the head (estimate)
thread_depth: 0.0005  # m, radial depth of the thread (major minus core radius of the screw; ISO thread: about 0.41 mm at 0.75 mm pitch)
clearance: 0.0001  # m, radial clearance of the shank in the bore and of the core at the hole's thread crest
countersink: 0.0005  # m, radial width of the 90 degree countersink at the bore's entry (estimate); 0 = none
ridge_thickness: 0.0003  # m, axial thickness of the hole's thread ridge
tooth_thickness: 0.00039  # m, axial thickness of the screw's thread tooth (axial play = pitch - ridge - tooth)
tooth_width: 0.001  # m, tangential width of the screw's thread tooth
engaged_turns: 0.6  # rev, turns from the thread start's drop until the head sits on the seat
grasp_offset: 0.012  # m, from the TCP down to the head's centre (the head sits below pybullet's finger hulls, which reach 11 mm below the TCP)
n_segments: 36  # 1, box facets per revolution of the hole's thread ridge
hole_position: null  # m, believed hole centre on the surface in the base frame (skill frame origin); null: the robot's work_point
hole_offset_std: 3.0e-05  # m, std of the true hole's x-y offset from the believed one
hole_offset_max: 8.0e-05  # m, largest true hole offset (kept below the 0.1 mm clearance)
friction: 0.3  # 1, friction coefficient of hole and seat (the screw carries 1.0), lightly oiled stainless (estimate)
friction_spread: 0.05  # 1, half-width of the uniform friction variation
seat_stiffness: 5000000.0  # N/m, contact stiffness of the seat under the head (a soft joint, e.g. an elastic washer; estimate)
seat_damping: 1000.0  # N s/m, contact damping of the seat
push_force: 15.0  # N, nominal axial push of the impedance set-point during search and tightening (+-timing_jitter)
start_gap: 0.002  # m, tip height above the surface during calibration
search_gap: 0.0055  # m, tip height above the believed thread start when the search begins
settle_time: 0.3  # s, standstill before the calibration window
insert_time: 0.8  # s, duration of the insert phase
load_time: 1.35  # s, time in which the search set-point descends from search_gap to the pushing depth
search_speed: 2.5  # rad/s, counter-clockwise hand speed of the search (Panda joint 7: at most 2.61 rad/s)
tighten_speed: 1.5  # rad/s, clockwise hand speed of the tightening
speed_ramp: 0.2  # s, duration of the speed ramps at the start and end of each turn
wrist_cw: 1.9  # rad, clockwise end of the hand's turn about z_S (0: E axes = S axes; Panda joint 7 = 0.785 + this)
wrist_ccw: -3.5  # rad, counter-clockwise end of the hand's turn about z_S
regrasp_time: 2.0  # s, time to turn the open hand back during a regrasp
unload_time: 0.15  # s, time to release and to re-apply the push around a regrasp
stop_time: 0.3  # s, time in which the hand stops after the thread start was detected
max_search_turns: 1.5  # rev, the search gives up after this many counter-clockwise revolutions
tighten_overshoot: 0.7  # rad, tightening turn beyond engaged_turns (angle-controlled tightening against the seat)
detect_force: 1.0  # N, commanded axial force (above its free-motion value) that arms the drop detection
detect_drop: 0.5  # 1, sinking of the TCP (in pitches) that the robot takes for the thread start's drop
hold_time: 0.4  # s, duration of the final hold
timing_jitter: 0.05  # 1, relative uniform jitter of insert time, hold time and push force
solver_iterations: 300  # 1, pybullet constraint-solver iterations this scene needs (at least; 80 lets the held screw stray 0.11 mm, 40 gives false drops, 20 lets the tooth slip off)
operation: screw_in  # screw_in (the TPEM paper's search and tightening) or unscrew (a tightened bolt turned out and lifted)
bolt_turns: 1.5  # rev, unscrew: thread engaged beyond the thread start when seated (the hole's thread start lies pitch * (1 + bolt_turns) above the tip)
breakaway_speed: 0.5  # rad/s, unscrew: the slow counter-clockwise turn that breaks the screw loose
unscrew_speed: 2.5  # rad/s, unscrew: counter-clockwise turning-out speed
pull_force: 3.0  # N, unscrew: axial pull while turning out (the tooth bears on the coil above; its leaving the thread start is felt as a jump)
loose_angle: 0.1  # rad, unscrew: hand turn after which the screw counts as broken loose
lift_height: 0.015  # m, unscrew: lift after turning out (more than the screw's length)
lift_time: 0.8  # s, unscrew: duration of the lift
