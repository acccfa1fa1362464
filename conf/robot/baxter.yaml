_target_: plugins.robots.baxter.Baxter
force_noise_std: 0.1  # N, std of the white noise on each force axis of the wrist sensor (Robotiq FT 300 signal noise)
torque_noise_std: 0.005  # N m, the same for each moment axis (FT 300 specification as quoted; estimate)
force_bias_std: 1.0  # N, std of the per-trial offset of each force axis (estimate; removed by the unloaded baseline)
torque_bias_std: 0.05  # N m, the same for moments (estimate)
tactile_noise_std: 500.0  # Pa, std of the white noise of each taxel (estimate, about 10 mN on a 4 x 5.3 mm taxel)
tactile_spread: 0.002  # m, std of the spatial spread of a contact's pressure over the pad, folded back at its edges (estimate)
model_error: 0.1  # 1, relative std of the link mass/inertia perturbation of the control model (gripper inertias are estimates)
cart_stiffness_trans: 3000.0  # N/m, Cartesian impedance translational stiffness (softer left the peg stuck on the plate)
cart_stiffness_rot: 100.0  # N m/rad, Cartesian impedance rotational stiffness (softer let the model error tilt the peg)
cart_damping_ratio: 1.0  # 1, damping ratio per Cartesian axis (1 = critically damped)
nullspace_stiffness: 0.3  # N m/rad, joint stiffness towards the start posture in the null space (low: wrist roll stability)
calibration_time: 0.2  # s, unloaded standstill averaged for the F/T baseline
estimate_cutoff: 20.0  # Hz, cut-off of the first-order low-pass on wrench_B (below the sensor's 50 Hz Nyquist)
