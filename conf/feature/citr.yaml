# CITR's coordinate-invariant feature (plugins/features/citr.py): per sample the dot
# products z_i . z_j (i <= j) of the end-effector vectors in the base frame, columns
# v.v v.w v.f v.t w.w w.f w.t f.f f.t t.t for v, w, f, t (products of m/s, rad/s, N, N m),
# unchanged by any rotation of the base frame (a table, wall or ceiling mounting).
_target_: plugins.features.citr.CITR
vectors: null       # subset of [v, w, f, t, p]: v linear velocity, w angular velocity, f force,
                    # t torque (wrench_B), p tool position minus the skill frame's origin (m);
                    # null: f, t and, where the trial has pose_B_E (or twist_B), v, w
                    # (a wrench-only log gives f.f f.t t.t); fit logs which it used
velocity: pose      # pose: v, w by backward differences of pose_B_E (first sample 0);
                    # twist: read from twist_B (UR RTDE actual_TCP_speed, TX90)
smoothing: null     # s; time constant of a causal first-order low-pass of v, w (null: none)
scalars: []         # one-column, frame-free trial signals appended after the products
period: null        # s; resample linearly onto 0, period, ... (null keeps the samples)
