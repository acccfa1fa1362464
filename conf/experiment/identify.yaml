# @package _global_
# Failure identification (docs/recorded.md, "Failure identification"): which failure each
# trial is, by a random forest on summary statistics, cross-validated in 5 stratified folds.
# On the UCI files: python -m framework experiment=identify dataset=recorded dataset.path=DIR dataset.format=uci
# The sequence model: detector=gru_classifier.
defaults:
  - override /protocol: identify
  - override /detector: forest
  - override /feature: signals
