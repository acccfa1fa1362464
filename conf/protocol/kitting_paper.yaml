# The kitting comparison's evaluation (plugins/protocols/kitting_paper.py): six unsupervised
# detectors trained on nominal executions, mean AUC across the six movements per modality
# combination (Table 4), per anomaly window (Table 5) and per anomaly type. Trials of
# task=kitting on robot=baxter (backend=), or of dataset= (recorded logs).
_target_: plugins.protocols.kitting_paper.KittingPaper
nominal: 18               # nominal executions (the paper: 18 from 5 participants)
anomalous: 180            # anomalous executions, spread over the task's anomaly outcomes (the paper: 180)
train_share: 0.67         # share of the nominal executions that train the detectors; the rest are judged
detectors: [ae, slstm, lstm_ed, lstm_vae, dagmm, lstm_dagmm]
combinations: null        # modality lists; null: all seven (F, V, T, F+V, F+T, V+T, F+V+T)
norms: [true, false]      # Table 4 with and without the wrench and velocity norms
window: [-1.0, 1.0]       # s around the anomaly's moment labelled anomalous (the paper's default)
windows: [[0.0, 0.0], [-0.5, 0.5], [-1.0, 1.0], [-2.0, 2.0], [0.0, 1.0], [-1.0, 0.0]]  # Table 5
detector_params: null     # per-detector parameter overrides, e.g. {ae: {epochs: 5}}; null: none
figures: true
