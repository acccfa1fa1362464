# Supervised SVM baseline (TPEM paper): RBF SVC on flattened, standardised 50 ms windows of
# pose and wrench, trained on successful and failed trials; alarm when the decision
# function is positive (towards the failed class) on `persistence` samples in a row.
_target_: plugins.detectors.svm.SVMDetector
period: 0.05               # s; grid of the windows (sample and hold from t = 0)
window: 10                 # grid samples per window, or a duration: 0.5s (ceil(d / period) samples)
C: 1.0                     # SVM regularisation (larger: fewer margin violations)
gamma: scale               # RBF width in 1/(standardised unit)^2, or 'scale' / 'auto' (sklearn)
class_weight: balanced     # 'balanced' reweights the rarer class; null for equal weights
persistence: 1             # samples the decision function must be positive in a row, or a duration: 0.1s
