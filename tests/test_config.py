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
