# Fully connected autoencoder (kitting comparison) on flattened 50 ms windows of successful
# trials; score = the window's mean squared reconstruction error (standardised units).
_target_: plugins.detectors.ae.AEDetector
period: 0.05               # s; grid of the windows (sample and hold from t = 0)
window: 10                 # grid samples per window, or a duration: 0.5s (ceil(d / period) samples)
hidden: 32                 # units of the encoder's and the decoder's hidden layer
latent: 4                  # units of the bottleneck
epochs: 30                 # passes over the training windows
batch_size: 64             # windows per Adam step
learning_rate: 0.001       # Adam step size
quantile: 1.0              # threshold = this quantile of the training windows' scores ...
margin: 2.0                # ... plus this many standard deviations of them
persistence: 1             # samples the score must exceed the threshold in a row, or a duration: 0.1s
seed: ${seed}              # the experiment's seed unless set; seed of initialisation and batches
