# One-class SVM baseline (TPEM paper): RBF one-class SVM on flattened, standardised 50 ms
# windows of successful trials; score = -decision function.
_target_: plugins.detectors.ocsvm.OCSVMDetector
period: 0.05               # s; grid of the windows (sample and hold from t = 0)
window: 10                 # grid samples per window, or a duration: 0.5s (ceil(d / period) samples)
nu: 0.05                   # upper bound on the fraction of training windows outside the boundary
gamma: scale               # RBF width in 1/(standardised unit)^2, or 'scale' / 'auto' (sklearn)
holdout: 0.25              # share of the successful training trials kept out of the fit, for the threshold
seed: ${seed}              # the experiment's seed unless set; draws the held-out trials
quantile: 1.0              # threshold = this quantile of the held-out windows' scores ...
margin: 0.0                # ... plus this many standard deviations of them
persistence: 1             # samples the score must exceed the threshold in a row, or a duration: 0.1s
