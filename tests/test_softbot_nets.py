"""The Softbot networks (plugins/detectors/softbot.py): conformance as a SampleClassifier
(MLP and a tiny LSTM, short schedules), learning the synthetic lead-through pushes, the
numpy forward pass against torch, the shared split, the heuristics and Table I's errors."""
import pickle

import numpy as np
import pytest
from softbot_synthetic import CLASSES, lead_trial

from framework.errors import ConfigError
from framework.testing import parametrize_with_checks
from plugins.detectors.softbot import Softbot, confusion, parse_arch, table_errors
from plugins.features.softbot_window import SoftbotWindow

SHORT = dict(epochs=2, batch_size=64)


@parametrize_with_checks([Softbot(**SHORT), Softbot(arch="LSTM1L8", **SHORT),
                          Softbot(arch="MLP2L16", force_threshold=0.3, vote=(5, 3), **SHORT)])
def test_conformance(check):
    check()


@pytest.fixture(scope="module")
def lead():
    feat = SoftbotWindow()
    train = [feat.transform(lead_trial(s, n=200, pushes=5)) for s in range(40)]
    test = [feat.transform(lead_trial(100 + s, n=500)) for s in range(4)]
    model = Softbot(epochs=2, batch_size=64, seed=3).fit(train)
    return train, test, model


def test_learns_force_and_direction(lead):
    _, test, model = lead
    y = np.concatenate([s.sample_labels for s in test])
    p = np.concatenate([model.predict(s) for s in test])
    d = np.concatenate([model.directions(s) for s in test])
    err = table_errors(y, p, d)
    # chance: 0.5 for force, 0.9 for direction, 10/11 combined (a short schedule on 8000 rows)
    assert err["force"] < 0.25 and err["direction"] < 0.6 and err["combined"] < 0.6, err
    assert model.classes_ == tuple(CLASSES)
    assert model.weights_["force"]["0.weight"].shape == (100, 440)
    h = model.history_
    assert set(h) == {"force", "direction"} and all(len(h[n][k]) == 6 for n in h for k in ("train", "validation"))
    assert h["force"]["validation"][-1] > h["force"]["validation"][0] - 0.05
    assert all(0.0 <= a <= 1.0 for n in h for k in ("train", "validation") for a in h[n][k])
    assert h["force"]["diverged"] == [] and h["direction"]["diverged"] == []


def test_probabilities_and_decisions_follow_the_two_nets(lead):
    _, test, model = lead
    X = test[0].values
    pf, pd = model.net_outputs(X)
    P = model._proba_rows(test[0].t, X)
    assert P.shape == (len(X), 11) and np.allclose(P.sum(axis=1), 1.0)
    assert np.allclose(P[:, 0], 1 - pf) and np.allclose(P[:, 1:], pf[:, None] * pd)
    dec = model._decide_rows(test[0].t, X)
    assert np.array_equal(dec, np.where(pf > 0.5, 1 + pd.argmax(1), 0))
    low = pickle.loads(pickle.dumps(model))
    low.force_threshold = 0.3
    assert (low._decide_rows(test[0].t, X) != 0).sum() >= (dec != 0).sum()


def test_numpy_forward_matches_torch(lead):
    import torch
    train, _, model = lead
    X = train[0].values[:50]
    Z = torch.as_tensor((X - model.mean_) / model.std_)
    for net, p in zip(("force", "direction"), model.net_outputs(X)):
        with torch.no_grad():
            ref = torch.softmax(model.torch_module(net)(Z), 1).numpy()
        assert np.allclose(ref[:, 1] if net == "force" else ref, p, atol=1e-10)
    lstm = Softbot(arch="LSTM2L8", epochs=1, batch_size=256).fit(train[:3])
    assert (lstm.steps_, lstm.width_) == (11, 40)
    Z = torch.as_tensor((X - lstm.mean_) / lstm.std_)
    with torch.no_grad():
        ref = torch.softmax(lstm.torch_module("direction")(Z), 1).numpy()
    assert np.allclose(ref, lstm.net_outputs(X)[1], atol=1e-10)


def test_same_split_for_every_architecture_and_plain_pickle(lead):
    train, _, model = lead
    other = Softbot(arch="MLP4L", epochs=1, batch_size=512, seed=3).fit(train)
    assert np.array_equal(other.split_, model.split_)
    assert len(model.split_) == round(0.1 * sum(len(s) for s in train))
    assert not np.array_equal(Softbot(epochs=1, seed=4).fit(train).split_, model.split_)
    blob = pickle.dumps(model)
    assert b"torch" not in blob
    restored = pickle.loads(blob)
    assert np.array_equal(restored.predict(train[0]), model.predict(train[0]))


def test_table_errors_and_confusion():
    y = np.array([0, 0, 0, 0, 1, 1, 2, 2])
    p = np.array([0, 0, 0, 1, 1, 0, 2, 1])
    e = table_errors(y, p)
    assert np.isclose(e["force"], 1 - (3 / 4 + 3 / 4) / 2)
    assert np.isclose(e["direction"], 1 - (1 / 2 + 1 / 2) / 2)
    assert np.isclose(e["combined"], 1 - (3 / 4 + 1 / 2 + 1 / 2) / 3)
    e = table_errors(y, p, y_direction=np.array([1, 1, 1, 1, 1, 1, 2, 2]))
    assert e["direction"] == 0.0
    m = confusion(y, p, 4)
    assert m.shape == (4, 4) and np.allclose(m[:3].sum(axis=1), 1) and not m[3].any()
    assert np.isclose(m[0, 1], 0.25) and np.isclose(m[2, 1], 0.5)
    with pytest.raises(ConfigError, match="same shape"):
        table_errors(y, p[:-1])


@pytest.mark.parametrize("params, match", [(dict(arch="MLP0L"), "arch"), (dict(arch="CNN3"), "arch"),
                                           (dict(vote=(3, 5)), "vote"), (dict(learning_rates=[]), "learning_rates"),
                                           (dict(force_threshold=1.5), "force_threshold"), (dict(epochs=0), "epochs")])
def test_bad_params_refused(params, match):
    with pytest.raises(ConfigError, match=match):
        Softbot(**params).validate()


def test_arch_names():
    assert parse_arch("MLP5L") == ("mlp", 5, 100) and parse_arch("LSTM2L300") == ("lstm", 2, 300)


def test_training_without_force_samples_is_refused(lead):
    train, _, _ = lead
    from framework.interfaces import FeatureSeq
    quiet = [FeatureSeq(s.t, s.values, s.columns, meta=dict(s.meta), sample_labels=np.zeros(len(s), np.int64))
             for s in train[:2]]
    with pytest.raises(ConfigError, match="with and without force"):
        Softbot(epochs=1).fit(quiet)


def test_the_weights_kept_are_the_best_validation_epochs(lead):
    _, _, model = lead
    for net in ("force", "direction"):
        val = model.history_[net]["validation"]
        e = model.best_epoch_[net]
        assert 1 <= e <= len(val) and val[e - 1] == max(val)


def test_a_diverging_rate_stops_and_the_next_starts_from_the_best_weights(lead):
    """At a learning rate of 1e4 the loss turns non-finite within the first epoch: that
    rate stops there, the next (0.1, then 0.01) starts again from the best weights so far
    (here the initial ones) and learns; the weights kept are never the diverged ones."""
    train, test, _ = lead
    model = Softbot(learning_rates=(1e4, 0.1, 0.01), epochs=2, batch_size=64, seed=3).fit(train)
    for net in ("force", "direction"):
        h = model.history_[net]
        assert h["diverged"] == [1], h
        assert len(h["validation"]) == 5 and np.isnan(h["validation"][0])
        assert model.best_epoch_[net] in (2, 3, 4, 5)
        assert all(np.all(np.isfinite(w)) for w in model.weights_[net].values())
    y = np.concatenate([s.sample_labels for s in test])
    err = table_errors(y, np.concatenate([model.predict(s) for s in test]),
                       np.concatenate([model.directions(s) for s in test]))
    assert err["force"] < 0.25 and err["direction"] < 0.6, err  # as the schedule without the first rate
