_target_: plugins.tasks.leadthrough.LeadThroughTask
duration: 60.0  # s, length of one trial (one lead-through session)
sample_rate: 25.0  # Hz, rate of the trial's samples (Softbot paper: 25 Hz); divides the robot's stream rate (tx90 25, ur5e 500, franka 1000)
region: [0.4, -0.2, 0.35, 0.6, 0.2, 0.65]  # m, box in the base frame the flange moves in (x_min, y_min, z_min, x_max, y_max, z_max) (estimate)
pitch: null  # rad, flange z axis tilted down from +x_B (facing out); null: 0, the Franka 0.6
roll: 0.3  # rad, each waypoint turns the flange about its z axis by a uniform draw within +- this
speed: 0.25  # m/s, flange speed limit of the moves (estimate)
joint_speed: 1.0  # rad/s, joint speed limit of the moves (estimate)
move_time: [0.8, 3.0]  # s, range of a move's duration (longer where the speed limits need it)
rest_probability: 0.5  # 1, chance that a rest follows a move
rest_time: [0.5, 4.0]  # s, range of a rest's duration (estimate)
force_min: 5.0  # N, lightest peak push (a fingertip touch; estimate)
force_max: 50.0  # N, firmest peak push (a firm push of the hand; estimate)
push_ramp: [0.1, 0.5]  # s, range of a push's rise and of its fall (minimum jerk; estimate)
push_hold: [0.3, 2.0]  # s, range of the time a push holds its peak (estimate)
push_gap: [0.5, 3.0]  # s, range of the gap between pushes (estimate)
label_threshold: 2.0  # N, a sample is labelled with the push's direction while its force is at least this, else none
settle_speed: 0.01  # rad/s, every joint below it (at a commanded rest) sets the settled flag (estimate)
settle_time: 0.2  # s, standstill at the start posture before the calibration window
