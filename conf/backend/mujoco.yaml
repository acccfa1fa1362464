_target_: plugins.backends.mujoco.MuJoCoBackend
physics_rate: 1000.0  # Hz, lowest physics rate: slower robots get ceil(physics_rate / control_rate) steps per cycle, torque held
timestep: null  # s, physics step; null = from physics_rate; must divide the control period
integrator: implicitfast  # implicitfast | euler | implicit | rk4: MuJoCo's integrator
solver: newton  # newton | cg | pgs: constraint solver
cone: pyramidal  # pyramidal | elliptic: friction cone
iterations: 100  # most solver iterations per physics step (stops once converged)
tolerance: 1.0e-12  # solver convergence tolerance (MuJoCo's 1e-8 stopped the Newton solver at wrong solutions on the key lock's stiff light contacts)
noslip_iterations: 0  # post-solve iterations removing slip; 0 = off
impratio: 1.0  # 1, frictional-to-normal impedance ratio (elliptic cones)
contact_timeconst: 0.02  # s, contact soft-constraint time constant (solref[0]); smaller = stiffer, >= 2 physics steps
contact_dampratio: 1.0  # 1, contact soft-constraint damping ratio (solref[1])
native_ccd: true  # MuJoCo's native convex collision (true) or the libccd fallback (false: slower, no wrong normals on stiff contacts)
contact_impedance: [0.9, 0.95]  # (dmin, dmax) in (0, 1), contact impedance (solimp[0:2]); nearer 1 = harder (light bodies need ~0.99)
min_contact_stiffness: 1000000.0  # N/m, least static stiffness of a movable scene body's contact: lighter parts get shorter contact time constants and the world a shorter physics step
