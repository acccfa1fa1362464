# @package _global_
# "My lab": a folder-per-trial F/T log at 200 Hz with phase-start files, described in a
# config folder of your own, outside the installed package. Copy this file to
# <your folder>/conf/experiment/my_lab.yaml and run from <your folder> (its conf/ is
# picked up automatically), or name the folder:
#
#   python -m framework experiment=my_lab dataset.path=/data/ft_logs             # ./conf/experiment/my_lab.yaml
#   python -m framework --config-dir docs/examples experiment=my_lab dataset.path=/data/ft_logs
#   python -m framework "hydra.searchpath=[file:///home/me/lab_conf]" experiment=my_lab dataset.path=/data/ft_logs
#
# Layout (rename to your recording's):
#   /data/ft_logs/ok/<trial>/ft.txt        t fx fy fz tx ty tz   (s, N, N m), 200 Hz
#   /data/ft_logs/ok/<trial>/phases.txt    one "name start_s" a line (approach 0, contact 0.51, press 0.515)
#   /data/ft_logs/failed/<trial>/...
defaults:
  - override /dataset: recorded
  - override /feature: signals
  - override /detector: tpem

dataset:
  path: ???                  # the folder holding ok/ and failed/
  format: folder
  files:
    "ft.txt": {signal: wrench_B, columns: [1, 2, 3, 4, 5, 6], units: [N, N, N, Nm, Nm, Nm]}
  phases_file: "phases.txt"
  label_map:                 # matched against each trial's path under `path` (ok/trial_00)
    "^ok/": success
    "^failed/": failure

feature:
  signals: [wrench_B]
  period: 0.05               # s: the detector sees 20 samples a second

detector:
  l: 0.1s                    # persistence in seconds: 2 samples at 0.05 s, 20 at the recorded 200 Hz
  segment_duration: 0.05     # s
  align: phases              # segments since each phase's start
  short_phases: merge        # a 5 ms contact phase has no sample at 0.05 s: merged into the press

protocol:
  train:
    success: 4               # successful trials drawn for training; every other trial is a test trial
