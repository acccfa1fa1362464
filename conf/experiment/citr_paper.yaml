# @package _global_
# The CITR paper's evaluation: python -m framework experiment=citr_paper
# Its parameters: conf/protocol/citr_paper.yaml.
defaults:
  - override /feature: citr
  - override /protocol: citr_paper
