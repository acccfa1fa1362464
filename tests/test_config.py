"""Every option of every config group composes and builds; YAML files match their plugins."""
from pathlib import Path

import pytest
import yaml
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra

from framework import registry
from framework.cli import CONF_DIR, GROUPS
from framework.errors import ConfigError, UnsupportedError
from framework.experiment import Context, build

registry.register_configs(CONF_DIR)
ALL = [(g, o) for g in GROUPS for o in registry.options(g, CONF_DIR)]


def _compose(overrides):
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base=None):
        return compose("config", overrides=overrides)


@pytest.mark.parametrize("group, option", ALL, ids=[f"{g}={o}" for g, o in ALL])
def test_every_option_composes_and_builds(group, option):
    """The option composes, its plugin builds, and the protocol it leads to checks
    (builds every plugin it needs) without simulating."""
    preset = group == "protocol" and (CONF_DIR / "experiment" / f"{option}.yaml").exists()
    # a paper protocol is run through its preset, which selects the feature it needs
    cfg = _compose([f"experiment={option}" if preset else f"{group}={option}"])
    if group == "dataset":
        return  # a dataset validates its files: test_recorded and test_door_analysis build them
    if group in registry.GROUPS:
        assert build(cfg, group).plugin_name == option
    ctx = Context(cfg)
    protocol = ctx.build("protocol")
    try:
        protocol.check(ctx)
    except UnsupportedError as exc:  # a robot the default task cannot use (pr2: no gripper for the peg),
        # or a task the default robot cannot do (kitting: Baxter's wrist sensor and tactile pads)
        assert group in ("robot", "task") and option in str(exc) and "\n" not in str(exc), exc
    except ConfigError as exc:  # a feature reading signals the default task does not give (softbot_window:
        # settled), a task without failures (leadthrough) or a per-sample classifier (softbot) for
        # the default train_test protocol
        assert (group == "feature" and f"feature {option!r} needs" in str(exc)) or \
            (group == "task" and "no failure outcomes" in str(exc)) or \
            (group == "detector" and "per-sample classifier" in str(exc)) or \
            (group in ("feature", "detector") and f"{group} {option!r}" in str(exc)  # framework.compat: a pair
             and ("features that give it" in str(exc) or "is supervised" in str(exc))), exc  # that cannot work
        assert "\n" not in str(exc), exc
    assert "protocol" in ctx.used


def test_every_group_has_options():
    for g in ("robot", "backend", "task", "feature", "detector", "protocol", "tracking", "experiment"):
        assert registry.options(g, CONF_DIR), g


@pytest.mark.parametrize("path", sorted(p for k in registry.GROUPS for p in (CONF_DIR / k).glob("*.yaml")),
                         ids=lambda p: f"{p.parent.name}/{p.name}")
def test_yaml_matches_the_plugin_signature(path: Path):
    kind, name = path.parent.name, path.stem
    node = yaml.safe_load(path.read_text())
    cls = registry.get(kind, name)
    assert node["_target_"] == f"{cls.__module__}.{cls.__qualname__}"
    assert set(node) - {"_target_"} == set(cls.param_names())
    defaults = cls.default_params()
    for key, value in node.items():
        if key == registry.SEED_PARAM and value == "${seed}":
            continue  # follows the experiment's one seed (0 by default, as the constructors)
        if key != "_target_":
            expected = list(defaults[key]) if isinstance(defaults[key], tuple) else defaults[key]
            assert value == expected, f"{path.name}: {key}={value!r}, constructor default {expected!r}"


# -- what a person reads: parameter values, the time line, --cfg job's units ----------------
def test_parameter_values_print_alike_from_yaml_and_command_line():
    from framework.params import show

    assert show(4.0) == show(4) == "4" and show(3) == "3"
    assert show(0.05) == "0.05" and show(1e-06) == "1e-06" and show(2.5e20) == "2.5e+20"
    assert show(True) == "True" and show("20ms") == "20ms" and show(None) == "None" and show(float("nan")) == "nan"


def test_the_time_line_adds_up_after_rounding():
    from plugins.protocols.train_test import time_line

    m = {"time_startup_s": 3.14, "time_checks_s": 0.04, "time_store_s": 2.06, "time_trials_s": 0.24,
         "time_fit_s": 0.34, "time_judge_s": 0.04, "time_logging_s": 4.14}
    m["time_total_s"] = sum(m.values())  # 10.0: each phase rounded alone would list 10.1... or 9.9
    line = time_line(m)
    assert line.startswith("startup 3.") and line.endswith("; total 10.0 s"), line
    shown = [float(x.split()[-2]) for x in line.split(";")[0].split(",")]
    assert round(sum(shown) * 10) == 100  # rounded alone: 3.1 + 0.0 + 2.1 + 0.2 + 0.3 + 0.0 + 4.1 = 9.8
    assert all(abs(a - b) < 0.1 for a, b in zip(shown, list(m.values())[:-1])), line
    assert time_line({"time_trials_s": 1.0, "time_fit_s": 2.0, "time_total_s": 3.0}) == (
        "trials 1.0 s, features and fit 2.0 s; total 3.0 s")  # no startup outside the command line


def test_yaml_comments_follow_their_keys():
    from framework.annotate import annotate, comments

    text = ("a: 1  # m, first\n"
            "b:            # a group\n"
            "  c: '#not a comment'  # s, the c\n"
            "  d: 2\n"
            "e: 3          # N, long\n"
            "              # and continued\n"
            "defaults:\n  - x: y  # not a key\n")
    notes = comments(text)
    assert notes == {("a",): "m, first", ("b",): "a group", ("b", "c"): "s, the c", ("e",): "N, long and continued"}
    out = annotate("a: 1\nb:\n  c: '#x'\n  d: 2\ne: 'a long string\n  wrapped'\nf: 4\n", {**notes, ("f",): "g"})
    assert out == ("a: 1  # m, first\nb:  # a group\n  c: '#x'  # s, the c\n  d: 2\n"
                   "e: 'a long string\n  wrapped'\nf: 4  # g\n")
    assert yaml.safe_load(out) == {"a": 1, "b": {"c": "#x", "d": 2}, "e": "a long string wrapped", "f": 4}


def test_every_parameter_of_the_default_experiment_has_its_doc():
    """--cfg job shows a comment (units, meaning) for every parameter of the default
    experiment's task, robot, backend, feature and detector, as their YAML files give."""
    from framework.annotate import config_notes

    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base=None):
        cfg = compose("config", return_hydra_config=True)
    choices = dict(cfg.hydra.runtime.choices)
    notes = config_notes([CONF_DIR], choices)
    for group in ("task", "robot", "backend", "feature", "detector"):
        missing = [k for k in cfg[group] if k != "_target_" and (group, k) not in notes]
        assert not missing, (group, missing)
