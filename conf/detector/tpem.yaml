# TPEM (skill-frame predictive encoding model): segment-wise mean and sigma of pose and
# wrench in the skill frame; alarm when |z| > k on l consecutive samples.
_target_: plugins.detectors.tpem.TPEM
k: 4.0                  # z-score threshold
l: 20                   # samples the threshold must be exceeded in a row, or a duration: 0.1s, 100ms (ceil(d / the feature's period) samples)
segment_duration: 0.05  # s; Delta t_s, the length of one segment (support point at its centre)
min_sigma_ratio: 0.02   # floor of sigma, relative to the channel's overall training std
align: time             # time: segments of the time since the skill's start; phases: since each phase's start (meta phases)
short_phases: merge     # align=phases: a phase without samples at the feature's period (or shorter than min_phase_duration) in a training trial: merge (into the next phase; the last into the previous; one warning) | error
min_phase_duration: null  # s; phases shorter than this are short too; null: only phases without samples
