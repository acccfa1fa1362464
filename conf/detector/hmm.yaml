# Gaussian HMM baseline (TPEM paper, hmmlearn) on the 50 ms grid of successful trials;
# score = -log-likelihood per step of the latest window (forward algorithm).
_target_: plugins.detectors.hmm.HMMDetector
period: 0.05               # s; grid of the windows (sample and hold from t = 0)
window: 10                 # grid samples per window, or a duration: 0.5s (ceil(d / period) samples)
n_components: 8            # hidden states
covariance_type: diag      # emission covariance: diag or full
n_iter: 50                 # Baum-Welch iterations at most
quantile: 1.0              # threshold = this quantile of the training windows' scores ...
margin: 2.0                # ... plus this many standard deviations of them
persistence: 1             # samples the score must exceed the threshold in a row, or a duration: 0.1s
seed: ${seed}              # the experiment's seed unless set; seed of the k-means initialisation
