# The Softbot paper's two networks on feature=softbot_window: force / no force, then the
# direction of the push (trained on the force samples); per-sample classes of the trial.
_target_: plugins.detectors.softbot.Softbot
arch: MLP5L                # MLP4L MLP5L MLP6L (layers of 100 ReLU) or LSTM1L400 LSTM2L200 LSTM2L300 LSTM5L100
learning_rates: [0.1, 0.01, 0.001]  # SGD (momentum 0.9) learning rates, in turn (paper)
epochs: 40                 # epochs per learning rate (paper: 40)
batch_size: 512            # rows per SGD step (paper)
validation: 0.1            # share of the rows held out for validation (paper: 10 %)
seed: ${seed}              # the experiment's seed unless set; split, initialisation and batches
force_threshold: 0.5       # force when the force net's probability exceeds it (paper's heuristic lowers it, e.g. 0.3)
vote: null                 # null or [length, needed]: paper's heuristic [5, 3], the majority of the last five
