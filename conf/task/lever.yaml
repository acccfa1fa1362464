_target_: plugins.tasks.lever.LeverTask
lid_length: 0.07  # m, hinge axis to the lid's free edge (a 70 mm charge-port cover)
lid_width: 0.07  # m, along the hinge axis
lid_thickness: 0.003  # m
lid_mass: 0.05  # kg, cover with its hinge arm
notch: 0.012  # m, how far the free edge overhangs the housing (the finger notch the rod reaches under)
latch_torque: 0.35  # N m, breakaway torque of the snap catch (about 5 N at the edge)
latch_angle: 0.0262  # rad, lid angle at which the catch breaks away (1.5 deg)
latch_release: 0.0175  # rad, over which the catch's torque falls to 0 after breakaway (1 deg)
latch_spread: 0.15  # relative, each trial's breakaway torque is drawn uniformly within +- this of latch_torque
latch_play: 0.0087  # rad, how far a stuck latch lets the lid turn before its rigid stop (0.5 deg)
spring_preload: 0.02  # N m, closing torque of the hinge's torsion spring at 0
spring_rate: 0.02  # N m/rad, its rate
hinge_friction: 0.01  # N m, Coulomb friction of the hinge (the engine's implicit joint friction)
hinge_damping: 0.002  # N m s/rad, viscous damping of the hinge
friction: 0.3  # Coulomb coefficient of the lid and housing surfaces (steel tool on painted plastic)
friction_spread: 0.05  # the friction of each trial is drawn uniformly in friction +- this
open_angle: 1.0472  # rad, lid angle (estimated from the rod's path) at which the lift stops (60 deg)
speed: 0.03  # m/s, speed of the rod's set-point along its arc
push_force: 3.0  # N, how hard the engage phase presses the rod on the lid (set-point push_force / stiffness into it)
max_force: 20.0  # N, limit of the commanded spring force
engagement: 0.005  # m, the rod's axis inside the free edge the robot believes in
slip_engagement: -0.0028  # m, the rod's axis from the true edge in the slip outcome (negative: outside, catching the corner)
position_error: 0.001  # m, the true lid lies within +- this (uniform) of the believed one, along the lid
radius_error_std: 0.001  # m, std of the believed hinge axis' error along the lid (clipped at 2.5 std)
start_clearance: 0.0015  # m, gap between the rod and the lid's underside before engage
tool_length: 0.08  # m, from the grasp (TCP) down to the rod's axis
rod_radius: 0.003  # m, radius of the tool's steel rod
lid_position: null  # m, the hinge axis' centre in the base frame; null: the rod's path centred on the robot's work point
settle_time: 0.3  # s, standstill before the calibration window
engage_time: 0.3  # s, the rod's rise onto the lid (minimum jerk)
hold_time: 0.3  # s, set-point held after the lift
stall_time: 0.5  # s, at the force limit (rod slower than speed / 5) after which the robot gives up
