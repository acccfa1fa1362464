# The Softbot paper's network input: at every sample the 11 most recent steps of the
# TX90's 20 raw signals (6 torques, 6 angles, flange x y z, rx ry rz, speed, settled) and
# their differences from the previous step: 11 x 40 = 440 columns (220 without differences).
_target_: plugins.features.softbot_window.SoftbotWindow
window: 11              # steps per row, the current one included (paper: 11)
differences: true       # add the 20 differences per step (false: the paper's MLP5L_ND input)
