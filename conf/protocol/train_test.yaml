# The plain protocol: fit the feature and detector on the training trials, judge the
# test trials (confusion matrix, missed failures, false alarms, latency, the model).
# Trials come from task/robot/backend (simulated, cached) or from a dataset.
_target_: plugins.protocols.train_test.TrainTest
train:                # outcome -> number of training trials; `failure` spreads over all failure outcomes
  success: 20         # (a dataset: label -> n; `success`/`failure` draw from every successful/failed label)
  failure: 0          # present, so that protocol.train.failure=5 needs no `+`; other outcomes: +protocol.train.<outcome>=n
test:                 # outcome -> number of test trials (simulated only: a dataset refuses other counts,
                      # its test trials are every trial not drawn for training)
  success: 20
  failure: 20
test_robot: null      # robot parameters that differ for the test trials, e.g. {mounting: wall} (simulated trials only)
