# @package _global_
# A tiny protocol that checks an installation in seconds (used by the tests):
# 3 training trials, 2 successful and 4 failed test trials (one per failure outcome).
# Three trials are too few for a TPEM hose: fitted on them, TPEM judged 14 of the default
# experiment's 20 successful test trials failed (20 training trials: 6), so the run says
# that its rates and figures are not meaningful. experiment=quick gives the default's.
protocol:
  train:
    success: 3
  test:
    success: 2
    failure: 4
caveat: "experiment=smoke checks an installation: 3 training trials are too few for the detector, so its rates and figures are not meaningful (experiment=quick or the default experiment are)"
