# The Softbot paper's evaluation (plugins/protocols/softbot_paper.py): Table I over the
# architectures, Table II, Fig. 6 to 8, the heuristics, online lead-through with the
# simulated operator, and the same on another servo arm. Trials of task=leadthrough on
# robot= (the TX90) and backend=; seeds derive from the top-level `seed`.
_target_: plugins.protocols.softbot_paper.SoftbotPaper
samples: 60000          # streamed samples simulated (the paper's data set: 747000, about 8.3 h at 25 Hz)
test_share: 0.2         # share of the trials held out whole (beyond the paper's 90/10 split by sample)
architectures: [MLP4L, MLP5L, MLP6L, MLP5L_ND, LSTM1L400, LSTM2L200, LSTM2L300, LSTM5L100]  # Table I
reference: MLP5L        # the network of Table II, Fig. 6-8, the heuristics and the online runs
epochs: null            # epochs per learning rate of the MLPs; null: the detector's (the paper's 40)
lstm_epochs: 2          # epochs per learning rate of the LSTMs (the paper's 40: about 4 h per LSTM on 2 cores); null: epochs
heuristics:             # Sec. III-B
  force_threshold: 0.3  # the lowered threshold on the force network's probability (default 0.5)
  vote: [5, 3]          # the buffer of the last five classifications, absolute majority 3
online:                 # Sec. IV-B/C; null: skip
  points: 4             # random reachable points to lead the flange to
  key_poses: 5          # poses led to and recorded, then played back
  order: [1, 2, 1, 3, 4, 3, 1, 2, 1, 3, 5]  # the playback order (the paper's Fig. 9 stacking)
  speed: 0.05           # m/s, the lead-through speed along the pushed direction
  max_time: 40.0        # s, per point
  tolerance: 0.01       # m, the operator's "close enough"
other:                  # the same on another servo arm; null: skip
  robot: franka         # commanded in joint positions by the same servo
  samples: 15000
  points: 2
figures: true
