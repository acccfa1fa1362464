"""The kitting comparison's multimodal feature (plugins/features/kitting_multimodal.py):
its columns per modality subset, the values against direct numpy, the online step equal
to the batch rows, and bad input refused with one line."""
import numpy as np
import pytest

from framework.errors import ConfigError, InvalidInput
from framework.registry import load_plugins
from framework.testing import check_feature
from framework.trial import Trial
from plugins.features.kitting_multimodal import KittingMultimodal


def kitting_trial(n=50, seed=0):
    rng = np.random.default_rng(seed)
    sig = {"ft_E": rng.normal(0, 5, (n, 6)), "twist_B": rng.normal(0, 0.1, (n, 6)),
           "tactile_left": np.abs(rng.normal(0, 1e3, (n, 28))), "tactile_right": np.abs(rng.normal(0, 1e3, (n, 28))),
           "q": rng.normal(0, 1, (n, 7))}
    labels = (np.arange(n) > 30).astype(np.int64)
    return Trial(np.arange(n) * 0.01, sig, "failure", onset=0.3, meta={"classes": ["normal", "anomalous"]},
                 sample_labels=labels)


def _feature(**kw):
    return KittingMultimodal(**kw).validate()


def test_registered():
    assert load_plugins()["feature"]["kitting_multimodal"].cls is KittingMultimodal


def test_all_modalities_against_numpy():
    tr = kitting_trial()
    f = _feature(tactile_stats=["std", "max", "top5", "mean"])
    x = f.transform(tr)
    assert x.columns[:8] == ("fx", "fy", "fz", "tx", "ty", "tz", "|f|", "|t|")
    assert x.values.shape == (50, 8 + 8 + 2 * 4)
    w, v = tr["ft_E"], tr["twist_B"]
    assert np.allclose(x.values[:, :6], w) and np.allclose(x.values[:, 6], np.linalg.norm(w[:, :3], axis=1))
    assert np.allclose(x.values[:, 7], np.linalg.norm(w[:, 3:], axis=1))
    assert np.allclose(x.values[:, 8:14], v) and np.allclose(x.values[:, 15], np.linalg.norm(v[:, 3:], axis=1))
    L = tr["tactile_left"]
    i = x.columns.index("tactile_left.std")
    assert np.allclose(x.values[:, i], L.std(axis=1)) and np.allclose(x.values[:, i + 1], L.max(axis=1))
    assert np.allclose(x.values[:, i + 2], np.sort(L, axis=1)[:, -5:].mean(axis=1))
    assert np.allclose(x.values[:, i + 3], L.mean(axis=1))
    assert np.array_equal(x.sample_labels, tr.sample_labels) and x.onset == 0.3


@pytest.mark.parametrize("mods, norms, width, name", [
    (["wrench"], False, 6, "F"), (["velocity"], True, 8, "V"), (["tactile"], True, 2, "T"),
    (["tactile", "wrench"], True, 10, "F+T"), (["wrench", "velocity", "tactile"], False, 14, "F+V+T")])
def test_subsets(mods, norms, width, name):
    f = _feature(modalities=mods, norms=norms)
    x = f.transform(kitting_trial())
    assert x.values.shape[1] == width == len(f.columns) and f.name == name
    need = set(f.requires)
    assert ("ft_E" in need) == ("wrench" in mods) and ("tactile_left" in need) == ("tactile" in mods)


def test_step_equals_rows():
    tr = kitting_trial()
    f = _feature(tactile_stats=["std", "top5"])
    x = f.transform(tr)
    for k in (0, 17, 49):
        row = f.step(tr["ft_E"][k], tr["twist_B"][k], [tr["tactile_left"][k], tr["tactile_right"][k]])
        assert np.array_equal(row, x.values[k])


def test_a_wrench_only_log_with_the_wrench_modality():
    tr = kitting_trial()
    only = Trial(tr.t, {"ft_E": tr["ft_E"]}, "success")
    assert _feature(modalities=["wrench"]).transform(only).values.shape == (50, 8)
    with pytest.raises(ConfigError, match="needs signals twist_B, tactile_left, tactile_right"):
        _feature().transform(only)


@pytest.mark.parametrize("params, match", [
    ({"modalities": []}, "modalities"), ({"modalities": ["force"]}, "modalities"),
    ({"modalities": ["wrench", "wrench"]}, "modalities"), ({"norms": "yes"}, "norms"),
    ({"tactile_stats": ["median"]}, "tactile_stats"), ({"tactile": []}, "tactile")])
def test_bad_params(params, match):
    with pytest.raises(ConfigError, match=match):
        _feature(**params)


def test_bad_samples():
    tr = kitting_trial()
    bad = tr["twist_B"].copy()
    bad[7, 2] = np.nan
    with pytest.raises(InvalidInput, match=r"'twist_B' contains NaN or inf \(at sample, column \[7, 2\]\)"):
        _feature().transform(Trial(tr.t, {**tr.signals, "twist_B": bad}, "success"))
    f = _feature(modalities=["wrench"])
    with pytest.raises(InvalidInput, match="'ft_E' must have 6 columns"):
        f.step(np.zeros(5))
    with pytest.raises(InvalidInput, match="not numeric"):
        f.step("abc")
    with pytest.raises(InvalidInput, match="needs signal 'ft_E'"):
        f.step(None)
    with pytest.raises(ConfigError, match="top5 needs at least 5 taxels"):
        _feature(modalities=["tactile"], tactile_stats=["top5"]).step(pads=[np.ones(4), np.ones(4)])


def test_conformance():
    check_feature(KittingMultimodal(), trials=[kitting_trial(seed=i) for i in range(3)])
    check_feature(KittingMultimodal(modalities=["tactile"], tactile_stats=["max", "mean"]), trials=[kitting_trial(seed=3)])
