"""The fit cache (framework.fits, Context.fit_many): a fit made before on the same data
by the same detector code and parameters is loaded, not made again; anything that
changes the result changes the key; a damaged entry is fitted again."""
import numpy as np
import pytest
from omegaconf import OmegaConf

from framework.experiment import Context
from framework.fits import fit_key
from framework.testing import synthetic_sequences


def _ctx(tmp_path, enabled=True):
    return Context(OmegaConf.create({"workers": 1, "cache": {"dir": str(tmp_path), "enabled": enabled}}))


def _ae(ctx, **params):
    return ctx.build("detector", "ae", **{"epochs": 2, **params})


def test_key_follows_params_data_and_labels(tmp_path):
    ctx = _ctx(tmp_path)
    seqs = synthetic_sequences(3, seed=1, length=1.0)
    base = fit_key(_ae(ctx), seqs)
    assert base == fit_key(_ae(ctx), synthetic_sequences(3, seed=1, length=1.0))
    assert fit_key(_ae(ctx, epochs=3), seqs) != base
    assert fit_key(_ae(ctx), synthetic_sequences(3, seed=2, length=1.0)) != base
    assert fit_key(_ae(ctx), seqs[:2]) != base
    assert fit_key(_ae(ctx), seqs, ["success"] * 3) != base
    bumped = seqs[0].values.copy()
    bumped[5, 0] += 1e-12  # one bit of one value
    from dataclasses import replace
    assert fit_key(_ae(ctx), [replace(seqs[0], values=bumped), *seqs[1:]]) != base


def test_second_fit_comes_from_the_cache_and_scores_the_same(tmp_path):
    train = synthetic_sequences(3, seed=1, length=1.0)
    test = synthetic_sequences(2, seed=3, length=1.0, anomaly=True)
    ctx = _ctx(tmp_path)
    (det, cpu, hit), = ctx.fit_many([(_ae(ctx), train, None)])
    assert not hit and cpu > 0 and ctx.fits.misses == 1
    again = _ctx(tmp_path)
    (det2, cpu2, hit2), = again.fit_many([(_ae(again), train, None)])
    assert hit2 and cpu2 == pytest.approx(cpu) and again.fits.hits == 1
    assert det2 is not det
    for x in test:
        np.testing.assert_array_equal(det2.score(x), det.score(x))
    # another parameter: fitted, not loaded
    (_, _, hit3), = again.fit_many([(_ae(again, epochs=3), train, None)])
    assert not hit3


def test_damaged_entry_is_fitted_again(tmp_path, caplog):
    train = synthetic_sequences(2, seed=1, length=1.0)
    ctx = _ctx(tmp_path)
    ctx.fit_many([(_ae(ctx), train, None)])
    folder = ctx.fits.folder(fit_key(_ae(ctx), train))
    (folder / "model.skops").write_bytes(b"not a zip")
    again = _ctx(tmp_path)
    (det, _, hit), = again.fit_many([(_ae(again), train, None)])
    assert not hit and again.fits.discarded == [str(folder)]
    assert "discarded and fitted again" in caplog.text
    assert (folder / "model.skops").read_bytes()[:2] == b"PK"  # stored anew
    assert not [p for p in folder.parent.iterdir() if p.name.endswith(".tmp")]


def test_disabled_cache_stores_nothing(tmp_path):
    ctx = _ctx(tmp_path, enabled=False)
    train = synthetic_sequences(2, seed=1, length=1.0)
    (_, _, hit), = ctx.fit_many([(_ae(ctx), train, None)])
    assert not hit and not (tmp_path / "fits").exists()
