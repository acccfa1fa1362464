"""The conformance suite of framework.testing over every registered plugin of every kind
(found by iterating the registry, never a hand-written list of plugins), one test id per
plugin and check, and over the templates of plugins/_templates (the template task also
on the template robot, on every registered backend).

Kept affordable on 2 cores: detectors with many epochs or iterations and tasks run with
the cheaper parameters of ``CHEAPER`` (keyed by registered name; a plugin without an
entry runs with its defaults), and each task's checks run once, on the default
experiment's robot and backend (or the first robot that can do the task), for its first
failed outcome (its only outcome where it has no failure).
"""
from __future__ import annotations

import pytest
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra

from framework import registry
from framework.cli import CONF_DIR
from framework.errors import UnsupportedError
from framework.experiment import construct
from framework.testing import check_robot, check_task, checks, parametrize_with_checks, synthetic_trials
from framework.trial import is_success
from plugins._templates.dataset_template import SavedTrials
from plugins._templates.detector_template import ZScore
from plugins._templates.feature_template import ForceSpeed
from plugins._templates.protocol_template import FalseAlarmRate
from plugins._templates.robot_template import Arm6
from plugins._templates.task_template import PressTask

DEG = 3.141592653589793 / 180
#: cheaper parameters of built-in plugins: (kind, name) -> overrides
CHEAPER = {
    ("detector", "hmm"): {"n_components": 4, "n_iter": 20},
    ("detector", "lstm_vae"): {"hidden": 16, "epochs": 4},
    ("detector", "omnianomaly"): {"hidden": 16, "flows": 2, "epochs": 4},
    ("detector", "dagmm"): {"hidden": 16, "epochs": 6},
    ("detector", "lstm_dagmm"): {"hidden": 8, "epochs": 6},
    ("detector", "ae"): {"epochs": 5},
    ("detector", "lstm_ed"): {"hidden": 8, "epochs": 5},
    ("detector", "slstm"): {"hidden": 8, "epochs": 5},
    ("detector", "softbot"): {"epochs": 2, "batch_size": 64},
    ("task", "door"): {"speed": 0.1, "open_angle": 30 * DEG, "collision_angle_range": (6 * DEG, 18 * DEG)},
    ("task", "leadthrough"): {"duration": 2.0},
}


def _plugin(kind: str, name: str):
    """The registered plugin ``name`` with its defaults and the cheaper overrides; not
    validated here (a dataset validates its files in its own check)."""
    params = {**registry.get(kind, name).default_params(), **CHEAPER.get((kind, name), {})}
    return construct(kind, name, params, validate=False)


def _default(kind: str) -> str:
    """The option the default experiment (conf/config.yaml) selects for ``kind``."""
    GlobalHydra.instance().clear()
    registry.register_configs(CONF_DIR)
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base=None):
        cfg = compose("config")
    GlobalHydra.instance().clear()
    from framework.experiment import plugin_name

    return plugin_name(kind, cfg[kind])


def _cases(kind: str, context=lambda plugin: {}) -> list:
    cases = []
    for name in registry.available(kind):
        plugin = _plugin(kind, name)
        cases += [pytest.param(fn, id=f"{name}-{check}") for check, fn in checks(kind, plugin, **context(plugin))]
    return cases


def _task_context(task) -> dict:
    backend = _plugin("backend", _default("backend"))
    robots = [_default("robot")] + [r for r in registry.available("robot") if r != _default("robot")]
    for name in robots:
        robot = _plugin("robot", name)
        try:
            task.check_supported(robot, backend)
        except UnsupportedError:
            continue
        # one failed outcome (label, onset, signals, meta, the same trial again from the
        # same seed); every outcome of each task runs in the task's own tests
        return {"robot": robot, "backend": backend, "outcomes": [next((o for o in task.outcomes if not is_success(o)), task.outcomes[0])]}
    raise AssertionError(f"no registered robot can do task {task.plugin_name!r} on {backend.plugin_name!r}")


def _robot_context(robot):
    return {"backend": _plugin("backend", _default("backend"))}


def _backend_context(backend):
    return {"robot": _plugin("robot", _default("robot"))}


def _feature_context(feature):
    """Features that read signals the toy trials lack get trials that carry them."""
    if feature.plugin_name == "softbot_window":  # torques, angles, settled flag of a lead-through
        from softbot_synthetic import lead_trial
        return {"trials": [lead_trial(1, n=120), lead_trial(2, n=80, twist=False)]}
    if feature.plugin_name == "kitting_multimodal":  # wrist wrench, end-point velocity, finger pads
        from test_kitting_multimodal import kitting_trial
        return {"trials": [kitting_trial(seed=1), kitting_trial(seed=2)]}
    return {}


#: kind -> the companions its checks run with
CONTEXTS = {"robot": _robot_context, "backend": _backend_context, "task": _task_context,
            "feature": _feature_context}
CASES = [pytest.param(case.values[0], id=f"{kind}-{case.id}")
         for kind in registry.GROUPS for case in _cases(kind, CONTEXTS.get(kind, lambda plugin: {}))]


@pytest.mark.parametrize("check", CASES)
def test_registered_plugin(check):
    check()


def test_every_kind_and_plugin_is_checked():
    """Every registered plugin of every kind has checks (a new kind or plugin is picked up
    from the registry; none is listed by hand)."""
    ids = [case.id for case in CASES]
    for kind in registry.GROUPS:
        for name in registry.available(kind):
            assert any(i.startswith(f"{kind}-{name}-check_") for i in ids), (kind, name)


# ---------------------------------------------------------------------------------------
# the templates of plugins/_templates, each with its kind's checks as a third party runs them
@parametrize_with_checks([ZScore(), ForceSpeed(), SavedTrials(), FalseAlarmRate()])
def test_templates(check):
    check()


@parametrize_with_checks([Arm6()], backend=_plugin("backend", _default("backend")))
def test_robot_template(check):
    check()


@parametrize_with_checks([PressTask()], robot=_plugin("robot", _default("robot")),
                         backend=_plugin("backend", _default("backend")))
def test_task_template(check):
    check()  # check_task: every outcome once, the first twice


@pytest.mark.parametrize("backend", [b for b in registry.available("backend") if b in PressTask.backends])
def test_task_template_on_robot_template(backend):
    """The template task on the template robot on every registered backend it declares
    (measured, Franka, seeds 0/1: the soft pad sinks 0.59/0.56 mm on pybullet, 0.59/0.55 on
    MuJoCo, 1.84/1.74 on Drake, whose point contact has one point where the others have
    four, each with the pad's stiffness): the robot's checks (the Sim contract with it), the task's, and the outcomes as the task's
    docstring states them (read from the robot's estimated wrench and the task's meta)."""
    engine = _plugin("backend", backend)
    check_robot(Arm6(), engine)
    trials = check_task(PressTask(), Arm6(), engine)
    assert set(trials["success"].signals) == set(Arm6.provides) | set(PressTask.adds)
    press = {o: -tr["wrench_S"][tr.t > tr.t[-1] - 0.2, 2].mean() for o, tr in trials.items()}  # N, into the box
    depth = {o: tr.meta["final_tip_depth"] for o, tr in trials.items()}  # m below the true top
    assert abs(press["success"] - PressTask().push_force) < 0.3 * PressTask().push_force, press
    assert abs(press["no_surface"]) < 0.5 and depth["no_surface"] > 0.003, (press, depth)
    assert depth["soft_surface"] > depth["success"] + 3e-4 and abs(depth["success"]) < 2e-4, depth


def test_dataset_template_loads_saved_trials(tmp_path):
    for i, trial in enumerate(synthetic_trials(2)):
        trial.save(tmp_path / f"{i}.npz")
    found = dict(checks("dataset", SavedTrials(path=str(tmp_path))))
    assert "check_load_gives_labelled_trials" in found  # yielded only where the dataset validates
    for fn in found.values():
        fn()


def test_templates_import_only_the_framework():
    """A template is copied into another package: it imports no plugin and no engine."""
    import ast
    from pathlib import Path

    import plugins._templates as templates

    for path in sorted(Path(templates.__file__).parent.glob("*_template.py")):
        tree = ast.parse(path.read_text())
        modules = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
        modules |= {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
        roots = {m.split(".")[0] for m in modules}
        assert not roots & {"plugins", "pybullet", "pydrake"}, f"{path.name} imports {sorted(modules)}"
