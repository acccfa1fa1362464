"""The door haptics paper's analysis: circle fits, tangential force and binning, the
real-data plugin, door_prob (eqs. 2-4, 8) and its baselines, the rigid-collision model,
recognition on the real data, and the CLI on the real data."""
import numpy as np
import pytest

from framework import registry
from framework.errors import ConfigError
from framework.interfaces import FeatureSeq
from framework.testing import angle_force_sequences, check_feature
from framework.trial import Trial
from plugins.datasets.door_haptics import DoorHaptics
from plugins.protocols.door_paper.excess_force import excess_at, excess_force
from plugins.protocols.door_paper.recognition import evaluate_folds, fill_unreached, inner_dimension
from plugins.protocols.door_paper.table1 import smoothed
from plugins.detectors.door import ConstThreshold, DoorProb, RatioThreshold
from plugins.features.door_tangential import DoorTangential, angle_and_tangential, bin_forces, fit_circle

CENTRE = np.array([0.6, 0.3, 0.8])
RADIUS = 0.7


def arc(deg_from, deg_to, n, noise, seed=0, start=np.pi):
    rng = np.random.default_rng(seed)
    th = np.radians(np.linspace(deg_from, deg_to, n))
    p = CENTRE + RADIUS * np.column_stack([np.cos(start + th), np.sin(start + th), np.zeros(n)])
    return p + rng.normal(0, noise, p.shape), th


def tangential_truth(theta_rad):
    deg = np.degrees(theta_rad)
    return 4.0 + 20.0 * np.exp(-deg / 3.0) + 0.1 * deg  # N: a latch, then a slowly stiffening spring


def door_trial(seed=0, max_deg=40.0, radial=3.0, noise=0.001, mechanism="toy_1", perceived=RADIUS + 0.05):
    """A synthetic opening: handle on a circle about a vertical hinge, a known force."""
    n = 800
    t = np.linspace(0, 4.0, n)
    theta = np.radians(max_deg) * (1 - np.cos(np.pi * t / t[-1])) / 2
    rng = np.random.default_rng(seed)
    r_hat = np.column_stack([np.cos(np.pi + theta), np.sin(np.pi + theta), np.zeros(n)])
    tangent = np.cross([0, 0, 1.0], r_hat)
    p = CENTRE + RADIUS * r_hat + rng.normal(0, noise, (n, 3))
    applied = tangential_truth(theta)[:, None] * tangent + radial * r_hat
    wrench = np.hstack([-applied, np.zeros((n, 3))])  # on the tool: the reaction
    quat = np.tile([0, 0, 0, 1.0], (n, 1))
    meta = {"mechanism": mechanism, "mechanism_class": "refrigerator", "operator": "pr2", "operation": 1,
            "radius": RADIUS, "perceived_radius": perceived}
    return Trial(t, {"pose_B_E": np.hstack([p, quat]), "wrench_B": wrench}, "success", meta=meta), theta


# ---------------------------------------------------------------------------------------
def test_circle_fit_after_the_fact_recovers_radius_and_axis():
    p, _ = arc(0, 40, 300, noise=0.002)
    centre, axis, radius = fit_circle(p)
    assert abs(radius - RADIUS) < 0.01
    assert abs(abs(axis @ [0, 0, 1]) - 1) < 1e-3
    assert axis[2] > 0  # the path turns positively about the returned axis
    assert np.linalg.norm(centre[:2] - CENTRE[:2]) < 0.015


def test_online_fit_with_radius_prior_on_a_short_noisy_arc():
    p, _ = arc(0, 8, 60, noise=0.01, seed=3)
    free = fit_circle(p, axis=[0, 0, 1])[2]
    centre, axis, radius = fit_circle(p, prior_radius=RADIUS + 0.05, sigma_r=0.10, sigma_pos=0.01, axis=[0, 0, 1])
    assert abs(radius - RADIUS) < 0.08
    assert abs(radius - RADIUS) <= abs(free - RADIUS) + 1e-9  # the prior helps where the arc cannot tell
    assert np.allclose(axis, [0, 0, 1])


def test_tangential_force_of_a_known_field():
    p, th = arc(0, 30, 50, noise=0.0)
    r_hat = (p - CENTRE) / RADIUS
    tangent = np.cross([0, 0, 1.0], r_hat)
    applied = tangential_truth(th)[:, None] * tangent + 5.0 * r_hat + np.array([0, 0, -2.0])
    angle, ft = angle_and_tangential(p, -applied, CENTRE, np.array([0, 0, 1.0]))
    assert np.allclose(angle, th, atol=1e-9)
    assert np.allclose(ft, tangential_truth(th), atol=1e-9)


def test_binning_means_and_nan_where_not_reached():
    angle = np.radians([0.2, 0.7, 1.5, 3.1, 3.9, 40.0, -1.0])
    force = np.array([1.0, 3.0, 5.0, 7.0, 9.0, 100.0, 100.0])
    v = bin_forces(angle, force, bin_deg=1.0, max_deg=5)
    assert v[0] == 2.0 and v[1] == 5.0 and v[3] == 8.0
    assert np.isnan(v[2]) and np.isnan(v[4])
    # bin starts stored in radians land in their own bin
    assert np.array_equal(bin_forces(np.radians(np.arange(36.0)), np.arange(36.0)), np.arange(36.0))


@pytest.mark.parametrize("online", [False, True])
def test_feature_recovers_the_haptic_vector(online):
    trial, _ = door_trial()
    v = DoorTangential(online=online).transform(trial)
    assert v.columns[0] == "force_deg_0" and len(v.values) == 36
    dense = np.linspace(0, np.radians(40), 20001)
    truth = bin_forces(dense, tangential_truth(dense))
    err = np.abs(v.values - truth)[3:]  # the first degrees carry the latch's steep slope
    assert np.nanmax(err) < (0.6 if online else 0.3)
    assert abs(v.meta["radius_est"] - RADIUS) < (0.03 if online else 0.01)


def locked_trial(seed, perceived_hinge=True):
    """A locked door: the handle hardly moves (1 mm of play, 0.5 mm noise) while the force
    along the true tangent rises at 15 N/s."""
    n = 600
    t = np.linspace(0, 3.0, n)
    rng = np.random.default_rng(seed)
    r_hat = np.array([-1.0, 0.0, 0.0])
    tangent = np.cross([0, 0, 1.0], r_hat)
    p = CENTRE + RADIUS * r_hat + np.outer(np.minimum(t, 0.5) * 0.002, tangent) + rng.normal(0, 0.0005, (n, 3))
    applied = np.outer(15.0 * t, tangent)
    meta = {"mechanism": "toy_1", "mechanism_class": "refrigerator", "operator": "pr2", "operation": 1,
            "perceived_radius": RADIUS + 0.03}
    if perceived_hinge:
        meta["perceived_hinge"] = list(CENTRE + np.array([0.01, -0.02, 0.0])) + [0.0, 0.0, 1.0]
    quat = np.tile([0, 0, 0, 1.0], (n, 1))
    return Trial(t, {"pose_B_E": np.hstack([p, quat]), "wrench_B": np.hstack([-applied, np.zeros((n, 3))])},
                 "locked", onset=0.0, meta=meta)


def test_online_estimate_of_a_door_that_does_not_move():
    # the path cannot tell the circle: the perceived hinge keeps the tangent and its sense
    # (a circle guessed from the noise had read the rising force as about 0 or negative)
    for seed in range(8):
        seq = DoorTangential(online=True).sequence(locked_trial(seed))
        assert seq.values[-50:, 1].mean() > 40.0, seed
        assert np.abs(np.degrees(seq.values[:, 0])).max() < 1.0, seed


def test_smoothing_for_table1_keeps_the_meta():
    seq = DoorTangential(online=True).sequence(locked_trial(0))
    out = smoothed(seq, 0.1)
    assert out.meta == seq.meta and out.onset == seq.onset and out.label == seq.label and out.columns == seq.columns
    assert np.array_equal(out.values[:, 0], seq.values[:, 0])
    k = np.searchsorted(seq.t, 0.1 + seq.t[0])
    assert np.isclose(out.values[-1, 1], seq.values[-k:, 1].mean())


def test_check_feature_on_simulated_and_real_trials():
    check_feature(DoorTangential(), [door_trial(seed=s)[0] for s in range(2)])
    # recorded vectors pass through (check_feature's missing-signal rule is about pose_B_E)
    real = DoorHaptics().load()[0]
    assert np.array_equal(DoorTangential().transform(real).values, real["force_tangential"][:, 0])
    coarse = DoorTangential(bin_deg=2.0).transform(real).values
    assert np.allclose(coarse, real["force_tangential"][:, 0].reshape(-1, 2).mean(axis=1))


# ---------------------------------------------------------------------------------------
def test_dataset_loads_the_readme_counts():
    trials = DoorHaptics().load()
    assert len(trials) == 304
    ops = {o: sum(t.meta["operator"] == o for t in trials) for o in ("human", "cody", "pr2")}
    assert ops == {"human": 117, "cody": 107, "pr2": 80}
    classes = sorted((sum(t.meta["mechanism_class"] == c for t in trials) for c in
                      ("office_cabinet", "refrigerator", "kitchen_cabinet", "freezer")), reverse=True)
    assert classes == [183, 67, 31, 23]
    assert len({t.meta["mechanism"] for t in trials}) == 23
    assert sum(np.isnan(t["force_tangential"]).sum() for t in trials) == 8
    tr = trials[0]
    assert tr["angle"].shape == (36, 1) and np.allclose(tr.t, np.arange(36)) and tr.label == "success"
    assert len(DoorHaptics(operators=["pr2"]).load()) == 80


def test_dataset_missing_path_is_one_clear_line(tmp_path):
    missing = tmp_path / "nowhere.csv"
    with pytest.raises(ConfigError) as err:
        DoorHaptics(path=str(missing)).load()
    msg = str(err.value)
    assert "\n" not in msg and str(missing) in msg and "dataset.path" in msg
    with pytest.raises(ConfigError):
        DoorHaptics(operators=["robot"]).validate()


# ---------------------------------------------------------------------------------------
def vec(values, mechanism, cls="refrigerator", operation=None, operator="human"):
    from framework.interfaces import FeatureVec

    meta = {"mechanism": mechanism, "mechanism_class": cls, "operator": operator, "bin_deg": 1.0}
    if operation is not None:
        meta["operation"] = operation
    v = np.asarray(values, float)
    return FeatureVec(v, tuple(f"force_deg_{k}" for k in range(len(v))), "success", meta)


def test_door_prob_first_operation_weights_by_hand():
    data = [vec([1, 0], "m1"), vec([3, 0], "m1"), vec([10, 4], "m2"), vec([50, 50], "other", cls="freezer")]
    det = DoorProb(min_sigma=1e-3, max_deg=2).fit(data)
    mu, var = det.first_operation("refrigerator", exclude="m3")
    # eq. 2-4: m1's two trials weigh 1/2 each, m2's one trial 1
    assert np.allclose(mu, [6.0, 2.0])
    assert np.allclose(var, [(0.5 * 25 + 0.5 * 9 + 16) / 2, (0.5 * 4 + 0.5 * 4 + 4) / 2])
    # the mechanism itself is left out of its own first-operation model
    mu1, _ = det.first_operation("refrigerator", exclude="m1")
    assert np.allclose(mu1, [10, 4])
    # the threshold is mu + n sigma, and score = force - threshold
    thr = det.threshold_curve({"mechanism_class": "refrigerator", "mechanism": "m3"})
    assert np.allclose(thr, mu + 3 * np.sqrt(var))
    s = det.score(vec([6.0, np.nan], "m3"))
    assert np.isclose(s[0, 0], -3 * np.sqrt(var[0])) and np.isnan(s[1, 0])


def test_door_prob_map_moves_towards_the_data_with_more_operations():
    rng = np.random.default_rng(0)
    base = [vec(rng.normal(6 + j, 1.0, 5), f"m{j}", operation=i + 1) for j in range(4) for i in range(4)]
    det = DoorProb(min_sigma=0.1, max_deg=5).fit(base)
    prior_mu, _ = det.first_operation("refrigerator", exclude="new")
    errors = []
    for k in (1, 3, 10, 30):
        prev = rng.normal(20.0, 2.0, (k, 5))
        mu, var = det.nth_operation(prev, "refrigerator", exclude="new")
        errors.append(np.abs(mu - 20.0).mean())
        assert np.all(np.abs(mu - 20.0) < np.abs(prior_mu - 20.0) + 1e-9)
    assert errors == sorted(errors, reverse=True) and errors[-1] < 0.5 * errors[0]
    # previous openings are found in the fit by mechanism, operator and operation
    ops = base + [vec(np.full(5, 20.0), "new", operation=1), vec(np.full(5, 21.0), "new", operation=2)]
    det.fit(ops)
    assert det._previous({"mechanism": "new", "operator": "human", "operation": 3}).shape == (2, 5)
    assert det._previous({"mechanism": "new", "operator": "human", "operation": 1}).shape == (0, 5)


def test_ratio_and_const_thresholds():
    r = RatioThreshold(r=2.0, initial_deg=2.0, max_deg=4).fit([vec([1, 1, 1, 1], "a")])
    assert np.allclose(r.ratio_curve([5.0, 8.0, 3.0, 20.0]), [10, 16, 16, 16])
    assert np.allclose(r.score(vec([5.0, 8.0, 3.0, 20.0], "b")).ravel(), [-5, -8, -13, 4])
    # an initial force <= 0 (the hook not yet loading the handle) gives no threshold, not an alarm
    assert np.all(np.isinf(r.ratio_curve([-0.5, 0.0, 3.0, 20.0])))
    assert not (r.score(vec([-0.5, -0.2, 3.0, 20.0], "b")) > 0).any()
    c = ConstThreshold(c=10.0, max_deg=4).fit([vec([1, 1, 1, 1], "a")])
    assert np.allclose(c.score(vec([5.0, 8.0, 3.0, 20.0], "b")).ravel(), [-5, -2, -7, 10])


def test_fill_unreached_takes_the_reached_bin_before_or_the_first_after():
    X = np.array([[np.nan, 2.0, np.nan, np.inf, 5.0, np.nan], [np.nan] * 6])
    out = fill_unreached(X)
    assert np.array_equal(out[0], [2.0, 2.0, 2.0, 2.0, 5.0, 5.0]) and np.isnan(out[1]).all()
    assert np.isnan(X[0, 0])  # the input is left as it was


def test_excess_force_and_false_alarm_rate_by_hand():
    F = np.array([[1.0, 2.0, 3.0]])
    assert excess_force(F, np.array([[2.0, 2.0, 5.0]])) == (0.0, 1.0)
    fa, ex = excess_force(F, np.array([[0.5, 3.0, 3.0]]))
    assert np.isclose(fa, 1 / 3) and np.isclose(ex, 0.5)
    fa, ex = excess_force(F, np.array([[0.5, 3.0, 3.0]]), valid=np.array([[False, True, True]]))
    assert fa == 0.0 and np.isclose(ex, 0.5)
    assert np.isnan(excess_force(np.array([[np.nan]]), np.array([[1.0]]))[0])
    assert excess_at([0.0, 0.02, 0.2], [9.0, 4.0, 1.0], 0.05) == 4.0


@pytest.mark.parametrize("cls", [DoorProb, ConstThreshold, RatioThreshold], ids=lambda c: c.__name__)
def test_critical_value_separates_alarm_from_none(cls):
    """Just above the critical value the opening raises no alarm; just below, it does
    (Table 1 sets its operating points by this share of openings)."""
    fit = toy_sequences(6, 1) + toy_sequences(6, 4, cls="other")
    for seq in toy_sequences(3, 3) + toy_sequences(3, 5, anomaly=True):
        det = cls().fit(fit)
        v = det.critical_value(seq)
        assert np.isfinite(v)
        for value, alarms in ((v + 1e-6, False), (v - 1e-6, True)):
            d = cls(**{det.parameter: value}).fit(fit)
            assert bool((d.score(seq) > 0).any()) == alarms, (value, alarms)
    # a force that never loads the handle: no ratio threshold, no r alarms
    quiet = toy_sequences(1, 3)[0]
    quiet = FeatureSeq(quiet.t, np.column_stack([quiet.values[:, 0], -np.ones(len(quiet.t))]), quiet.columns,
                       meta=quiet.meta)
    assert RatioThreshold().fit(fit).critical_value(quiet) == -np.inf


# ---------------------------------------------------------------------------------------
def toy_sequences(n, seed, anomaly=False, cls="toy"):
    return angle_force_sequences(n, seed, anomaly, mechanism_class=cls)


def test_monitor_takes_the_trial_meta():
    det = DoorProb().fit(toy_sequences(6, 1) + toy_sequences(6, 4, cls="other"))
    seq = toy_sequences(1, 3, anomaly=True)[0]
    batch = det.alarm(seq)
    mon = det.monitor(seq.meta)
    assert np.array_equal(batch, [mon.update(t, x) for t, x in zip(seq.t, seq.values)])


# ---------------------------------------------------------------------------------------
def test_recognition_on_the_real_data_beats_chance():
    trials = DoorHaptics().load()
    vecs = [DoorTangential().transform(t) for t in trials]
    X = fill_unreached(np.array([v.values for v in vecs]))
    assert np.isfinite(X).all()
    mech = np.array([v.meta["mechanism"] for v in vecs])
    cls = np.array([v.meta["mechanism_class"] for v in vecs])
    n = len(vecs)
    loo = [(np.delete(np.arange(n), i), np.array([i])) for i in range(n)]
    acc, pred, used, tested = evaluate_folds(X, mech, loo, [3], classifiers=("knn1", "knn3"))
    chance = max(np.unique(mech, return_counts=True)[1]) / n
    for c in ("knn1", "knn3"):
        assert 0 <= acc[c][0] <= 1 and acc[c][0] > chance
    assert tested.all() and (used >= 1).all()
    lomo = [(np.flatnonzero(mech != m), np.flatnonzero(mech == m)) for m in np.unique(mech)]
    acc, pred, _, _ = evaluate_folds(X, cls, lomo, [2, 3])
    chance = max(np.unique(cls, return_counts=True)[1]) / n
    for c in ("knn1", "knn3", "svm"):
        assert 0 <= acc[c].min() and acc[c].max() <= 1 and acc[c].max() > chance


def test_cli_runs_the_paper_on_the_real_data(cli):
    res = cli("experiment=door_paper", "dataset=door_haptics", "tracking=none", "dataset.operators=[human]",
              "protocol.max_components=3")
    assert res.returncode == 0, res.stderr[-2000:]
    out = res.stdout
    assert "door haptics paper on real openings: 117 trials" in out
    assert "91.8 %" in out and "86.4 %" in out and "specific mechanism" in out and "door_prob" in out


def test_cli_simulated_path_without_the_door_task_says_so(cli):
    """The simulated path names its task (protocol.task); one that is not installed is
    refused in one line that points to the real recordings."""
    assert "no_such_door" not in registry.available("task")
    res = cli("experiment=door_paper", "tracking=none", "protocol.task=no_such_door")
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert "no_such_door" in lines[-1] and "dataset=door_haptics" in lines[-1]


def test_inner_dimension_picks_the_informative_components_on_the_training_part():
    """Two classes that differ only along the 3rd coordinate, with a large uninformative
    1st coordinate: the inner split picks 3 coordinates; leaving whole groups out of the
    inner split is respected. After PCA (the class axis becomes PC2) the variance rule
    keeps 1 dimension and fails, the inner split keeps 2."""
    rng = np.random.default_rng(0)
    n = 40
    y = np.repeat(["a", "b"], n // 2)
    Z = np.column_stack((rng.normal(0, 10.0, n), rng.normal(0, 0.1, n), np.where(y == "a", -1.0, 1.0)
                         + rng.normal(0, 0.05, n)))
    assert inner_dimension(Z, y, np.arange(n), 3) == 3
    # one group per class: nothing of the same class outside the group, so no dimension helps
    assert inner_dimension(Z, y, (y == "a").astype(int), 3) == 1
    X = Z @ np.eye(3)
    folds = [(np.delete(np.arange(n), i), np.array([i])) for i in range(n)]
    _, pred_v, used_v, _ = evaluate_folds(X, y, folds, [1, 2, 3], classifiers=("knn1",), dim_rule="variance")
    _, pred_i, used_i, _ = evaluate_folds(X, y, folds, [1, 2, 3], classifiers=("knn1",), dim_rule="inner")
    assert (used_v == 1).all() and (used_i == 2).all()
    assert (pred_i["knn1"] == y).mean() >= 0.9 > 0.7 > (pred_v["knn1"] == y).mean()


def test_cli_simulated_paper_small(cli):
    """The simulated path end to end on 2 kitchen cabinets opened twice by the Franka,
    each locked and colliding at both operations: Table 1 runs every detector at the
    lowest threshold of its sweep that keeps the collision-free openings free of alarms
    (at most 5 % of the 2 per operation: none) and the locked doors are caught by the fixed threshold."""
    if "door" not in registry.available("task"):
        pytest.skip("the door task is not installed")
    res = cli("experiment=door_paper", "tracking=none", "workers=1", "protocol.robots=[franka]",
              "protocol.mechanisms=[kitchen_cabinet_1,kitchen_cabinet_2]")
    assert res.returncode == 0, res.stderr[-2000:]
    out = res.stdout
    assert "4 trials, 2 mechanisms" in out
    points = [line for line in out.splitlines() if "collision-free openings alarm" in line]
    assert len(points) == 6 and all(": 0/2 collision-free" in line for line in points), points
    rows = {tuple(line.split(",")[:3]): line.split(",") for line in out.splitlines()
            if line.startswith(("door_prob,", "const_threshold,", "ratio_threshold,"))}
    assert len(rows) == 12
    for op in ("1", "2"):
        n, detected = int(rows[("const_threshold", "locked", op)][3]), int(rows[("const_threshold", "locked", op)][4])
        assert n == 2 and detected == 2


def test_table1_detection_times_alarms_by_the_one_rule_of_the_evaluation():
    from plugins.protocols.door_paper.table1 import detection

    t = np.arange(10) * 0.1
    force = np.arange(10) * 2.0  # N
    early = detection(t, force, np.array([0, 0, 1, 0, 0, 0, 0, 1, 1, 0]), onset=0.5)
    assert early["early"] and not early["detected"] and np.isnan(early["latency"])
    late = detection(t, force, np.array([0, 0, 0, 0, 0, 0, 0, 1, 1, 0]), onset=0.5)
    assert late["detected"] and not late["early"]
    assert np.isclose(late["latency"], 0.2) and np.isclose(late["excess"], 14.0 - 10.0)
    none = detection(t, force, np.zeros(10), onset=0.5)
    assert not none["detected"] and not none["early"]
