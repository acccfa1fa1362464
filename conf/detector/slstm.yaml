# Stacked LSTM prediction (Malhotra et al. 2015) on 50 ms windows of successful trials:
# two LSTM layers predict the window's last `horizon` samples from the ones before; score =
# negative log-likelihood of the prediction error under a Gaussian fitted on set-aside
# nominal trials.
_target_: plugins.detectors.slstm.SLSTMDetector
period: 0.05               # s; grid of the windows (sample and hold from t = 0)
window: 10                 # grid samples per window, or a duration: 0.5s (ceil(d / period) samples)
horizon: 2                 # samples predicted at the window's end (less than window)
hidden: 16                 # LSTM units per layer (two layers)
epochs: 30                 # passes over the training windows
batch_size: 64             # windows per Adam step
learning_rate: 0.001       # Adam step size
error_holdout: 0.25        # share of the successful training trials set aside to fit the error Gaussian (0: none)
ridge: 0.001               # added to the error covariance's diagonal (standardised units^2)
quantile: 1.0              # threshold = this quantile of the training windows' scores ...
margin: 2.0                # ... plus this many standard deviations of them
persistence: 1             # samples the score must exceed the threshold in a row, or a duration: 0.1s
seed: ${seed}              # the experiment's seed unless set; seed of initialisation, batches and the set-aside draw
