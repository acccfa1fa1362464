_target_: plugins.robots.tx90.TX90
torque_noise_rel: 0.003  # 1, white noise of each motor torque as a share of the joint's rated effort (estimate)
model_error: 0.05  # 1, relative std of the link mass/inertia perturbation of the control model
cart_stiffness_trans: 10000.0  # N/m, Cartesian stiffness, high to act like the rigid position servo (estimate)
cart_stiffness_rot: 1000.0  # N m/rad, Cartesian rotational stiffness (estimate)
cart_damping_ratio: 1.0  # 1, damping ratio per Cartesian axis (1 = critically damped)
nullspace_stiffness: 20.0  # N m/rad, joint stiffness towards the start posture in the task null space
calibration_time: 0.2  # s, unloaded standstill before a skill
stream_rate: 25.0  # Hz, rate of the streamed signals (Softbot paper); divides the 1 kHz control cycle
servo_bandwidth: 50.0  # Hz, natural frequency of every joint of the position servo (JointServo; estimate)
servo_damping_ratio: 1.0  # 1, damping ratio of the position servo's joints (1 = critically damped)
coulomb_friction_rel: 0.02  # 1, Coulomb drive friction in the reported motor torque, share of the rated effort (estimate)
viscous_friction_rel: 0.01  # s/rad, viscous drive friction, share of the rated effort per rad/s (estimate)
friction_speed: 0.02  # rad/s, joint speed smoothing the Coulomb step (tanh(dq / friction_speed)) (estimate)
