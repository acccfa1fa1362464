_target_: plugins.tasks.push.PushTask
xi: 0.0  # rad, contact angle: the surface turned about x_B under the downward-pointing tool (paper: 0, +-45 degrees = +-0.7854)
phi: 0.0  # rad, contact angle: the surface turned about y_B (paper: 0, +-45 degrees); |xi|, |phi| <= 60 degrees
push_force: 20.0  # N, press of the sphere on the cap along its normal (the spring is capped so that spring + tool weight give it)
approach_time: 1.5  # s, the set-point moves from start_gap above the surface to the press depth (minimum jerk)
press_time: 3.0  # s, the set-point holds at the press depth
retract_time: 1.0  # s, the set-point returns to the start
start_gap: 0.01  # m, sphere's lowest point above the believed surface during calibration
depth_margin: 0.003  # m, set-point beyond push_force / stiffness below the believed surface (must exceed surface_error)
settle_time: 0.1  # s, standstill before the calibration window
surface_error: 0.001  # m, the true cap top lies within +- this along the normal of where the robot believes it
tool_radius: 0.025  # m, radius of the steel sphere (the paper's 50 mm sphere)
tool_offset: 0.03  # m, sphere centre from the end effector (TCP) along z_E
cap_radius: 0.015  # m, radius of the HDPE cap and of the force sensor under it
cap_height: 0.008  # m, thickness of the cap
sensor_height: 0.03  # m, length of the force sensor's cylinder under the cap (rigid)
cap_stiffness: 1700000.0  # N/m, HDPE cap contact stiffness: Hertz tangent stiffness of the 25 mm steel sphere at 20 N
cap_damping: 180.0  # N s/m, HDPE cap contact damping: loss factor 0.1 x sqrt(k x 2 kg)
soft_stiffness: 23000.0  # N/m, contact stiffness of the soft rubber cap (soft_surface outcome)
soft_damping: 40.0  # N s/m, its contact damping
friction: 0.25  # 1, HDPE on dry steel (0.2-0.3), mean
friction_spread: 0.03  # 1, half-width of the uniform friction variation between trials
position: null  # m, believed centre of the cap top in the base frame (skill frame origin); null: the robot's work_point
