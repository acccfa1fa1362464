_target_: plugins.tasks.plug.PlugTask
connector: rj45  # usb (USB 2.0 Standard-A plug 12.0 x 4.5 mm, detent follower in the receptacle) or rj45 (8P8C plug 11.68 x 8.0 mm, latch tab)
socket_position: null  # m, believed socket entry centre in the base frame (skill frame origin); null: the robot's work_point
socket_offset_std: 0.0001  # m, std of the true socket's x-y offset from the believed one
socket_offset_max: 0.0003  # m, largest socket offset
chamfer: 0.0005  # m, 45 degree entry chamfer on the bore's edges
plug_length: 0.045  # m, plug with its overmold, tip to back
plug_stickout: 0.035  # m, TCP (between the fingertips) to the plug tip
plug_mass: 0.03  # kg, plug with the clamped finger tips (for the solver, as the key task's key)
plug_inertia: 1.0e-05  # kg m^2, principal moments of the plug body
friction: 0.3  # 1, plastic on plastic / plated steel on steel friction coefficient (mean)
friction_spread: 0.05  # 1, half-width of the uniform friction variation
latch_preload: null  # N, latch spring force at rest; null: the connector's (rj45 5 N, usb 8 N)
latch_rate: null  # N/m, latch spring rate; null: the connector's (rj45 8000, usb 10000)
latch_damping: 5.0  # N s/m, viscous damping of the latch joint
latch_mass: 0.02  # kg, the latch link (catch or follower; heavier than the part so the explicit spring stays stable)
latch_height: 0.0012  # m, rj45: height of the tab's shoulder above the plug body
latch_engagement: 0.0008  # m, rj45: overlap of the resting catch with the tab's shoulder
ramp_length: 0.004  # m, rj45: length of the tab's ramp along the plug axis
land_length: 0.0025  # m, rj45: flat land between the ramp's top and the shoulder
tab_offset: 0.006  # m, rj45: plug tip to the start of the tab's ramp
tab_width: 0.006  # m, rj45: width of the tab (the jack's slot is 0.6 mm wider)
follower_size: 0.002  # m, usb: side of the detent follower's square bar (across the plug)
follower_angle: 0.61  # rad, usb: the follower's entry ramp to the insertion axis (35 degrees; the exit ramp 90 degrees - this)
follower_protrusion: 0.00095  # m, usb: how far the resting follower's edge reaches into the bore past its wall
follower_depth: 0.004  # m, usb: depth of the follower's axis below the receptacle face
window_depth: 0.00025  # m, usb: depth of the detent window in the plug's face
window_length: 0.002  # m, usb: length of the window along the plug axis
tongue_gap: 0.0015  # m, usb: depth of the receptacle tongue's front below the face
push_force: 10.0  # N, push of the insertion set-point beyond full depth (plug on the socket floor)
tug_force: 6.0  # N, pull of the tug set-point on a plug held at full depth (below USB's 10 N minimum extraction)
start_gap: 0.003  # m, plug tip distance in front of the socket face during calibration
settle_time: 0.3  # s, standstill before the calibration window
approach_time: 0.4  # s, duration of the approach phase
insert_time: 2.0  # s, duration of the insert phase
hold_time: 0.3  # s, duration of the hold phase
tug_time: 0.8  # s, duration of the tug phase
check_time: 0.4  # s, duration of the final check (the tug set-point held)
timing_jitter: 0.05  # 1, relative uniform jitter of each phase duration
solver_iterations: 50  # at least this many pybullet solver iterations in the plug scene
