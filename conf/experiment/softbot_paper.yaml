# @package _global_
# The Softbot paper's evaluation: python -m framework experiment=softbot_paper
# Its parameters: conf/protocol/softbot_paper.yaml.
defaults:
  - override /robot: tx90
  - override /task: leadthrough
  - override /feature: softbot_window
  - override /detector: softbot
  - override /protocol: softbot_paper
