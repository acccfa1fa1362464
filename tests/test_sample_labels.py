"""Per-sample labels (Trial.sample_labels, FeatureSeq.sample_labels) and the
SampleClassifier interface: its vote, its monitor and its conformance checks, on a
small classifier written here."""
import numpy as np
import pytest
from sklearn.linear_model import LogisticRegression

from framework.errors import ConfigError
from framework.interfaces import SampleClassifier, vote_filter
from framework.testing import labelled_sequences, parametrize_with_checks
from framework.trial import Trial


class _Logistic(SampleClassifier):
    plugin_name = "test_logistic"

    def __init__(self, C: float = 1.0, vote: tuple | None = None):
        self._store_params(locals())

    def fit(self, features, labels=None):
        X, y, classes = self.training_rows(features, "test_logistic")
        self.model_ = LogisticRegression(C=self.C, max_iter=500).fit(X, y)
        self.classes_ = classes
        return self

    def _proba_rows(self, t, X):
        return self.model_.predict_proba(X)


@parametrize_with_checks([_Logistic(), _Logistic(vote=(5, 3))])
def test_conformance(check):
    check()


def test_trial_sample_labels_round_trip(tmp_path):
    lab = np.array([0, 0, 2, 2, 1])
    tr = Trial(np.arange(5) * 0.04, {"q": np.zeros((5, 6))}, "success", meta={"classes": ["none", "a", "b"]},
               sample_labels=lab)
    back = Trial.load(tr.save(tmp_path / "t.npz"))
    assert back == tr and back.sample_labels.dtype == np.int64
    assert back != Trial(tr.t, dict(tr.signals), "success", meta=dict(tr.meta))
    assert Trial.load(Trial(tr.t, dict(tr.signals), "success").save(tmp_path / "u.npz")).sample_labels is None


@pytest.mark.parametrize("bad, meta", [(np.array([0, 1, 3, 0, 0]), {"classes": ["none", "a", "b"]}),
                                       (np.array([0, 1, 1, 0, 0]), {}),
                                       (np.array([0, 1, 1, 0]), {"classes": ["none", "a"]}),
                                       (np.array([0.0, 1, 1, 0, 0]), {"classes": ["none", "a"]})])
def test_trial_refuses_bad_sample_labels(bad, meta):
    with pytest.raises(ValueError, match="sample_labels"):
        Trial(np.arange(5) * 0.04, {"q": np.zeros((5, 1))}, "success", meta=meta, sample_labels=bad)


def test_vote_filter_majority_of_five():
    d = np.array([0, 3, 3, 0, 3, 2, 2, 2, 0, 0, 0])
    assert vote_filter(d, (5, 3)).tolist() == [0, 0, 0, 0, 3, 3, 0, 2, 2, 2, 0]
    assert vote_filter(d, None).tolist() == d.tolist()


def test_vote_streams_like_batch():
    clf = _Logistic(vote=(5, 3)).fit(labelled_sequences(6, seed=1))
    for s in labelled_sequences(3, seed=5):
        mon = clf.monitor()
        assert [mon.classify(t, x) for t, x in zip(s.t, s.values)] == clf.predict(s).tolist()


def test_unlabelled_training_names_the_remedy():
    seqs = labelled_sequences(2, seed=1)
    other = labelled_sequences(1, seed=2)[0]
    other.meta["classes"] = ["none", "x"]
    with pytest.raises(ConfigError, match="disagree"):
        _Logistic().fit(seqs + [other])
