# A trial classifier (protocol=identify names each trial's outcome with it; train_test uses
# it as a supervised detector): a random forest on summary statistics of the trial so far
# (per column mean, std, min, max, first, last; the time since the first sample, s).
_target_: plugins.classifiers.forest.ForestClassifier
n_estimators: 100       # trees
max_depth: null         # null: grown until pure
min_samples_leaf: 1
class_weight: null      # null | balanced (weights inverse to the outcome counts)
prefixes: 8             # training rows per trial: the full trial and earlier prefixes whose class is known; 1: full trials only
seed: ${seed}
