# Deep autoencoding Gaussian mixture model (Zong et al. 2018) on 50 ms windows of successful
# trials; score = sample energy of [latent, reconstruction features] under the mixture.
_target_: plugins.detectors.dagmm.DAGMMDetector
period: 0.05               # s; grid of the windows (sample and hold from t = 0)
window: 10                 # grid samples per window, or a duration: 0.5s (ceil(d / period) samples)
hidden: 32                 # tanh units of the autoencoder's hidden layer (each side)
latent: 2                  # dimension of the compressed z_c
components: 4              # K Gaussian components (the paper: 4 on KDDCUP99)
est_hidden: 10             # units of the estimation network (the paper: 10)
dropout: 0.5               # dropout of the estimation network while training (the paper: 0.5)
lambda_energy: 0.1         # lambda1: weight of the mean sample energy in the loss (the paper: 0.1)
lambda_cov: 0.005          # lambda2: weight of the inverse-variance penalty (the paper: 0.005)
ridge: 1.0e-06             # added to the mixture's covariances before the Cholesky factor
epochs: 30                 # passes over the training windows
batch_size: 64             # windows per Adam step
learning_rate: 0.001       # Adam step size
quantile: 1.0              # threshold = this quantile of the training windows' energies ...
margin: 2.0                # ... plus this many standard deviations of them
persistence: 1             # samples the score must exceed the threshold in a row, or a duration: 0.1s
seed: ${seed}              # the experiment's seed unless set; seed of initialisation, batches and dropout
