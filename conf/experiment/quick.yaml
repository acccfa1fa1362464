# @package _global_
# A shrunk protocol for a quick look, with the default experiment's kind of results:
# 12 training trials (TPEM on the default's 20 successful test trials: 6 false alarms from
# 12 or 20 training trials, 10 from 6, 14 from 3; no missed failure), 10 successful and
# 8 failed test trials: 30 trials, half of the default's 60.
protocol:
  train:
    success: 12
  test:
    success: 10
    failure: 8
