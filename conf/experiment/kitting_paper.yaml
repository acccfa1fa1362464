# @package _global_
# The kitting comparison: python -m framework experiment=kitting_paper
# Its parameters: conf/protocol/kitting_paper.yaml; recorded Baxter logs: add dataset=recorded
# (docs/examples/experiment/baxter_kitting_bags.yaml shows a layout).
defaults:
  - override /robot: baxter
  - override /feature: kitting_multimodal
  - override /protocol: kitting_paper
