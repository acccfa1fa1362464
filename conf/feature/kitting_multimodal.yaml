# The kitting comparison's per-sample multimodal feature (plugins/features/kitting_multimodal.py):
# any non-empty subset of the wrist wrench, the end-point velocity and the finger pads' taxel statistics.
_target_: plugins.features.kitting_multimodal.KittingMultimodal
modalities: [wrench, velocity, tactile]
norms: true                  # add |f|, |t| and |v|, |w|
tactile_stats: [std]         # per pad, over its 28 taxels: any of std (the paper's choice), max, top5, mean
wrench: ft_E                 # signal names: the wrist F/T reading (sensor frame),
velocity: twist_B            # the end-point velocity (base frame),
tactile: [tactile_left, tactile_right]  # the finger pads (Pa)
