# The default experiment: a Franka peg-in-hole on pybullet, monitored by TPEM.
# Every group below is a plugin kind; `python -m framework --help` lists the options.
defaults:
  - _self_
  - robot: franka
  - backend: pybullet
  - task: peg
  - feature: skill_frame
  - detector: tpem
  - protocol: train_test        # what the experiment does with the plugins above
  - tracking: local
  - executor: local           # where `workers` run: local processes or ray (executor=ray executor.address=auto)
  - optional dataset: null
  - optional experiment: null   # last: an experiment preset overrides everything above
  - override hydra/job_logging: stdout

seed: 0                 # the experiment's one seed: every trial's seed derives from it, its split and
                        # outcome; every plugin parameter named `seed` follows it unless set (${seed})
workers: 2              # processes that simulate trials (and fit detectors in the paper protocols); see executor
figures: true           # log figures (confusion matrix, hose) to MLflow
caveat: null            # why this preset's rates and figures are not meaningful (experiment=smoke): printed
                        # under the summary and tagged `caveat` (and `meaningful: false`) in MLflow

cache:
  dir: ${oc.env:FRAMEWORK_CACHE,.framework_cache}   # generated trials, keyed by config and seed
  enabled: true

hydra:
  run:
    dir: .framework/outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: .framework/multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
  output_subdir: null
  callbacks:
    sweep_runs:   # a multirun's parent MLflow run, made before its jobs (any launcher) and settled after
      _target_: framework.callbacks.SweepRuns
  job:
    chdir: false
