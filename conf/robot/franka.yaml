_target_: plugins.robots.franka.Franka
torque_noise_std: 0.03  # N m, std of the white noise of each joint torque sensor (estimate)
torque_bias_std: 0.2  # N m, std of the per-trial constant offset of each torque sensor (estimate)
model_error: 0.05  # 1, relative std of the link mass/inertia perturbation of the estimation model
cart_stiffness_trans: 2000.0  # N/m, Cartesian impedance translational stiffness
cart_stiffness_rot: 150.0  # N m/rad, Cartesian impedance rotational stiffness
cart_damping_ratio: 1.0  # 1, damping ratio per Cartesian axis (1 = critically damped)
nullspace_stiffness: 5.0  # N m/rad, joint stiffness towards the start posture in the task null space
calibration_time: 0.2  # s, unloaded standstill averaged for the external-torque baseline
estimate_cutoff: 50.0  # Hz, cut-off of the first-order low-pass on the external-torque estimate
mounting: table  # where the base stands: table (upright), wall (base z horizontal, x down) or ceiling (hanging); tasks stay in the world, the signals in the base frame
