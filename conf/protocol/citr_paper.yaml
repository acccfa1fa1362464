# The CITR paper's evaluation (plugins/protocols/citr_paper.py): fingerprints, SSIM
# tables, the rotation study, held-out and across-robot classification, on simulated
# executions (outcome success) of the robot groups below on the backend group. Trial
# seeds derive from the top-level `seed`.
_target_: plugins.protocols.citr_paper.CITRPaper
# group -> classes: name (the class label), robot, task (+ params), count of trials,
# kind (what the across-robot study matches; default the name), paper (the paper's class
# whose figure is printed beside ours; only where the task is the same kind of work).
# The paper's Table I: Franka 12 peg insertions, 2 Ethernet insertions, 2 lid leverings,
# 3 bolt unscrewings; UR5e 4 Ethernet insertions, 6 pushes, 15 leverings; UR10e 38
# insertions (three keys and a USB plug: here 28 key and 10 USB insertions), 20 pushes.
groups:
  franka:
    - {name: peg_insertion, robot: franka, task: peg, count: 12, kind: insertion, paper: peg_insertion}
    - {name: ethernet_insertion, robot: franka, task: plug, count: 2, kind: insertion, paper: ethernet_insertion, params: {connector: rj45}}
    - {name: lid_levering, robot: franka, task: lever, count: 2, kind: levering, paper: lid_levering}
    - {name: bolt_unscrewing, robot: franka, task: screw, count: 3, kind: unscrewing, paper: bolt_unscrewing, params: {operation: unscrew}}
  ur:
    - {name: insertion, robot: ur5e, task: plug, count: 4, kind: insertion, paper: insertion, params: {connector: rj45}}
    - {name: insertion, robot: ur10e, task: key, count: 28, kind: insertion, paper: insertion}
    - {name: insertion, robot: ur10e, task: plug, count: 10, kind: insertion, paper: insertion, params: {connector: usb}}
    - {name: push, robot: ur5e, task: push, count: 6, kind: push, paper: push}
    - {name: push, robot: ur10e, task: push, count: 20, kind: push, paper: push}
    - {name: levering, robot: ur5e, task: lever, count: 15, kind: levering, paper: levering}
# Table III: pushes at five contact angles (the push task's xi, phi in rad; names in degrees)
angle_study:
  robot: ur5e
  task: push
  count: 2
  conditions:
    - {name: "0/0", params: {xi: 0.0, phi: 0.0}}
    - {name: "+45/0", params: {xi: 0.7854, phi: 0.0}}
    - {name: "-45/0", params: {xi: -0.7854, phi: 0.0}}
    - {name: "0/+45", params: {xi: 0.0, phi: 0.7854}}
    - {name: "0/-45", params: {xi: 0.0, phi: -0.7854}}
# beyond the paper: every class again with the robot on a wall and on a ceiling (count
# trials each), classified by the classifiers trained on the table-mounted trials
mounting_study:
  mountings: [wall, ceiling]
  count: 2
sample_rates: {franka: 1000, ur5e: 100, ur10e: 100}  # Hz: libfranka 1 kHz; the paper's RTDE recordings at 100 Hz
fingerprint_width: 200   # columns fingerprints are resampled to for SSIM
n_rotations: 1000        # random rotations of the test data's frame (Fig. 7)
samples_per_trial: 200   # evenly spaced samples per trial in the per-sample classifiers
test_share: 0.5          # share of each class's trials held out (split by trial, seeded)
max_iter: 1000           # logistic regression iterations
heldout_width: 50        # columns of the fingerprints the fingerprint regression reads
figures: true
