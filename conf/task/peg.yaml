_target_: plugins.tasks.peg.PegTask
peg_diameter: 0.008  # m, steel peg diameter
peg_length: 0.05  # m, peg length
peg_stickout: 0.04  # m, distance from the TCP (between the fingertips) to the peg tip
clearance: 0.0001  # m, diametral clearance between hole and peg
hole_depth: 0.02  # m, depth of the bore
chamfer: 0.001  # m, width of the 45 degree chamfer at the hole entry
n_facets: 8  # 1, number of flat faces of the polygonal bore (inscribed radius = hole radius)
hole_position: null  # m, believed hole centre on the surface in the base frame (skill frame origin); null: the robot's work_point
hole_offset_std: 0.0003  # m, std of the true hole's x-y offset from the believed one
hole_offset_max: 0.0008  # m, largest true hole offset
friction: 0.4  # 1, dry steel-on-steel friction coefficient (mean)
friction_spread: 0.05  # 1, half-width of the uniform friction variation
lubricated_friction: 0.08  # 1, friction coefficient with water/oil (lubricated outcome), +-20 %
push_force: 15.0  # N, nominal downward push of the impedance set-point
sweep: 0.004  # m, set-point travels from -sweep to +sweep along the skill x axis and back
start_gap: 0.002  # m, peg tip height above the surface during calibration
settle_time: 0.3  # s, standstill before the calibration window
press_time: 0.5  # s, duration of the press phase
sweep_time: 2.0  # s, duration of each sweep phase
hold_time: 0.3  # s, duration of the final hold
timing_jitter: 0.05  # 1, relative uniform jitter of each phase duration
obstruction_depth: 0.002  # m, depth of the soft piece's top below the surface (+-25 %)
obstruction_thickness: 0.003  # m, thickness of the soft piece
obstruction_stiffness: 10000.0  # N/m, contact stiffness of the soft piece
obstruction_damping: 50.0  # N s/m, contact damping of the soft piece
blocker_recess: 0.0003  # m, depth of the blocking peg's top below the surface (x0.5..1.5)
solver_iterations: 100  # 1, least solver iterations a step from the grasp on (pybullet: the held peg within 0.05 mm of its grasp pose)
