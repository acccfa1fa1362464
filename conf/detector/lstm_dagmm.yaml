# DAGMM with an LSTM encoder-decoder as the compression network (the kitting comparison's
# best detector) on 50 ms windows of successful trials; score = sample energy.
_target_: plugins.detectors.lstm_dagmm.LSTMDAGMMDetector
period: 0.05               # s; grid of the windows (sample and hold from t = 0)
window: 10                 # grid samples per window, or a duration: 0.5s (ceil(d / period) samples)
hidden: 16                 # LSTM units of encoder and decoder; the encoder's final state is z_c
components: 4              # K Gaussian components
est_hidden: 10             # units of the estimation network
dropout: 0.5               # dropout of the estimation network while training
lambda_energy: 0.1         # lambda1: weight of the mean sample energy in the loss (Zong et al.: 0.1)
lambda_cov: 0.005          # lambda2: weight of the inverse-variance penalty (Zong et al.: 0.005)
ridge: 1.0e-06             # added to the mixture's covariances before the Cholesky factor
epochs: 30                 # passes over the training windows
batch_size: 64             # windows per Adam step
learning_rate: 0.001       # Adam step size
quantile: 1.0              # threshold = this quantile of the training windows' energies ...
margin: 2.0                # ... plus this many standard deviations of them
persistence: 1             # samples the score must exceed the threshold in a row, or a duration: 0.1s
seed: ${seed}              # the experiment's seed unless set; seed of initialisation, batches and dropout
