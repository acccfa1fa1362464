_target_: plugins.tasks.kitting.KittingTask
object: null  # name of the object (plugins.tasks.kitting.OBJECTS), null: drawn from the seed
table_height: -0.2  # m, z of the table top in the base frame
pick_position: [0.68, -0.3]  # m, nominal (x, y) where the person places the object
container_position: [0.6, -0.68]  # m, (x, y) of the container's centre (inner 300 x 250 x 200 mm)
home_position: [0.55, -0.35, 0.0]  # m, grasp point at Home
placement_offset: 0.03  # m, uniform +- offset of the object from pick_position, per axis
placement_yaw: 0.35  # rad, uniform +- yaw of the object
approach_height: 0.1  # m, Pre-pick above Pick
container_clearance: 0.04  # m, object bottom above the container walls at Pre-place
place_gap: 0.005  # m, object bottom above the container floor at Place
lift: 0.06  # m, extra rise in the middle of the transfer (movement 7) demonstration
movement_time: 1.4  # s, nominal DMP execution time of each movement
timing_jitter: 0.2  # 1, uniform +- relative change of each movement's execution time
grasp_dwell: 0.4  # s, standstill while the gripper closes (start of movement 5)
release_dwell: 0.4  # s, standstill while the gripper opens (start of movement 9)
settle_time: 0.2  # s, standstill before the calibration window
grip_force: null  # N per finger, null: the robot's grasp force
dmp_weights: 20  # 1, DMP basis functions per dimension
push_force: [20.0, 60.0]  # N, human collision: uniform range of the push magnitude
push_duration: [0.2, 0.6]  # s, human collision: uniform range of the push duration
push_link: hand  # robot frame or link the person pushes
slip_fraction: [0.1, 0.5]  # 1, slip: grip force as a fraction of what the object's coefficient needs
misgrasp_shift: [0.5, 0.8]  # 1, misgrasp: shift of a box's grasp along the pads, fraction of its half length
misgrasp_overlap: [0.006, 0.012]  # m, misgrasp: overlap of the pads with the object's top
anomaly_window: [0.15, 0.75]  # 1, fractions of the movement within which an anomaly starts
rotational_stiffness: 30.0  # N m/rad, the impedance's rotational stiffness (Baxter's 100 chatters, see the module)
