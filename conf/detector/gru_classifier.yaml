# A trial classifier (protocol=identify): one GRU layer over the standardised feature rows,
# a linear layer and a softmax give the class of the trial so far after each sample.
# Trained in torch (one CPU thread, seeded), scored in numpy. Resample long recordings
# first (feature=signals feature.period=0.02).
_target_: plugins.classifiers.gru.GRUClassifier
hidden: 16              # GRU units
epochs: 150             # full-batch Adam steps
learning_rate: 0.01
seed: ${seed}
