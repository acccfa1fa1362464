# Failure identification: stratified k-fold cross-validation of a trial classifier
# (detector=forest or gru_classifier) that names each trial's outcome (which failure, or
# success). Trials from a dataset (e.g. dataset=recorded dataset.format=uci) or simulated.
_target_: plugins.protocols.identify.Identify
folds: 5              # stratified folds (scikit-learn StratifiedKFold); every outcome needs at least this many trials
seed: null            # shuffling of the folds; null: the experiment's seed
trials:               # simulated trials only: outcome -> count; `failure` spreads over the task's failed outcomes
  success: 10
  failure: 40
success: true         # false: leave the successful trials out (failure kinds only)
