# OmniAnomaly (Su et al. 2019): GRU + VAE with stochastic variable connection and planar
# flows, on 50 ms windows of successful trials; score = negative reconstruction
# log-probability of the window's last sample.
_target_: plugins.detectors.omnianomaly.OmniAnomalyDetector
period: 0.05               # s; grid of the windows (sample and hold from t = 0)
window: 10                 # grid samples per window, or a duration: 0.5s (ceil(d / period) samples)
hidden: 32                 # GRU units (encoder and decoder) and dense units of the q step
latent: 4                  # dimension of z_t
flows: 4                   # planar normalising flow layers on q(z_t) (the paper: 20)
epochs: 30                 # passes over the training windows
batch_size: 64             # windows per Adam step
learning_rate: 0.001       # Adam step size
quantile: 1.0              # threshold = this quantile of the training windows' scores ...
margin: 2.0                # ... plus this many standard deviations of them
persistence: 1             # samples the score must exceed the threshold in a row, or a duration: 0.1s
seed: ${seed}              # the experiment's seed unless set; seed of initialisation, batches and latent samples
