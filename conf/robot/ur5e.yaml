_target_: plugins.robots.ur.UR5e
force_noise_std: 1.75  # N, white noise per force axis of the flange F/T sensor (UR5e datasheet force precision 3.5 N read as 2 sigma)
torque_noise_std: 0.1  # N m, white noise per moment axis (datasheet torque precision 0.2 N m read as 2 sigma)
force_bias_std: 2.0  # N, per-trial offset per force axis (datasheet force accuracy 4.0 N read as 2 sigma)
torque_bias_std: 0.15  # N m, per-trial offset per moment axis (datasheet torque accuracy 0.3 N m read as 2 sigma)
model_error: 0.05  # 1, relative std of the link mass/inertia perturbation of the control model
cart_stiffness_trans: 3000.0  # N/m, Cartesian impedance translational stiffness
cart_stiffness_rot: 100.0  # N m/rad, Cartesian impedance rotational stiffness
cart_damping_ratio: 1.0  # 1, damping ratio per Cartesian axis (1 = critically damped)
nullspace_stiffness: 5.0  # N m/rad, joint stiffness towards the start posture in the task null space
calibration_time: 0.2  # s, unloaded standstill averaged for the sensor baseline
mounting: table  # where the base stands: table (upright), wall (base z horizontal, x down) or ceiling (hanging); tasks stay in the world, the signals in the base frame
