"""Labels, MI ranking, the RBF stage classifier and its plain-JSON model file."""

import json

import numpy as np
import pytest

from jawgauge.control.features import FEATURE_NAMES, FeatureConfig, batch_features
from jawgauge.control.labels import label_agreement, stage_labels
from jawgauge.control.plant import PlantConfig, simulate_plant
from jawgauge.control.profiles import motion_profile
from jawgauge.control.stage import MODEL_FORMAT, StageClassifier, error_rates, load_model, normal_target, save_model, with_direction
from jawgauge.io import InputError

FEATURES = ("F1_A", "F2_A_per_s", "F3_A_per_s2", "theta_mr_deg")


@pytest.fixture(scope="module")
def run():
    t, e = motion_profile("mixed", duration_s=17.0)
    r = simulate_plant(t, e, PlantConfig.seed_instrument(), rng=np.random.default_rng(3))
    F, d = batch_features(r.motor_current_A, r.motor_angle_deg, r.expected_deg, FeatureConfig())
    xi, info = stage_labels(r.motor_angle_deg, r.jaw_measured_deg)
    return r, F, d, xi, info


@pytest.fixture(scope="module")
def fitted(run):
    r, F, d, xi, info = run
    keep = d != 0
    return StageClassifier(features=FEATURES, max_search_samples=1500, max_exact_samples=4000).fit(with_direction(F[keep], d[keep]), xi[keep])


def test_labels_of_a_play_operator():
    """Ideal play of width 6°: labels equal 'the jaw moves, and which way'."""
    t = np.arange(8000) * 1e-3
    motor = 30 * np.sin(2 * np.pi * 0.5 * t)
    jaw = np.empty_like(motor)
    j = 0.0
    for k, m in enumerate(motor):
        j = min(max(j, m - 3.0), m + 3.0)
        jaw[k] = j
    noisy = jaw + np.random.default_rng(0).normal(0, 0.002, len(jaw))
    xi, info = stage_labels(motor, noisy)
    truth = np.sign(np.gradient(jaw)).astype(int)
    assert info["width_deg"] == pytest.approx(6.0, abs=0.05)
    # the central difference spans ±5 ms, so at most ~5 samples per reversal may differ
    n_rev = 8
    assert np.count_nonzero(xi != truth) <= 2 * 6 * n_rev


def test_labels_agree_with_the_simulators_true_stage(run):
    r, F, d, xi, info = run
    ag = label_agreement(xi, r.stage)
    # the labels see the jaw angle, the truth the jaw's velocity inside a tick;
    # they can differ only around the starts and stops of the jaw (a few ms each)
    assert ag["overall"] > 0.97
    assert info["width_deg"] > 5.6  # at least the clearance (plus the cable's stretch)


def test_mutual_information_table_and_selection(fitted):
    table = {row["name"]: row["mutual_information"] for row in fitted.mutual_information_}
    assert set(table) == set(FEATURE_NAMES)
    for mi in table.values():
        assert mi["positive"] >= 0 and mi["negative"] >= 0
    # θmr says how far the play has been crossed: it must carry information
    assert table["theta_mr_deg"]["positive"] > 0.05
    assert fitted.selected_ == FEATURES


def test_classifier_beats_the_majority_class_by_far(run, fitted):
    r, F, d, xi, info = run
    y = normal_target(xi, d)
    pred = fitted.model_.normal(F, d)
    rates = error_rates(y, pred, d)
    assert set(rates) == {"B->N", "N->B"} and set(rates["B->N"]) == {"positive", "negative"}
    err = np.mean(pred != y)
    majority = min(np.mean(y), 1 - np.mean(y))
    assert err < 0.2 * majority, (err, majority)


def test_auto_selection_uses_mutual_information(run):
    r, F, d, xi, info = run
    keep = d != 0
    clf = StageClassifier(features="auto", max_search_samples=800, max_exact_samples=1500, mi_samples=4000).fit(with_direction(F[keep], d[keep]), xi[keep])
    mi = {row["name"]: np.mean(list(row["mutual_information"].values())) for row in clf.mutual_information_}
    best = max(mi.values())
    assert set(clf.selected_) == {n for n, v in mi.items() if v >= 0.25 * best}


def test_nystroem_path_is_no_worse_than_exact_on_a_subsample(run):
    r, F, d, xi, info = run
    keep = d != 0
    Fk, xk, dk = F[keep], xi[keep], d[keep]
    rng = np.random.default_rng(0)
    test = rng.random(len(xk)) < 0.3
    y = normal_target(xk[test], dk[test])
    errs = {}
    for method in ("exact", "nystroem"):
        clf = StageClassifier(features=FEATURES, method=method, max_search_samples=1000, max_exact_samples=2000, n_components=200)
        clf.fit(with_direction(Fk[~test], dk[~test]), xk[~test])
        errs[method] = np.mean(clf.model_.normal(Fk[test], dk[test]) != y)
    # Nystroem sees all samples: allow it the statistical spread of a 2000-sample subsample
    n = 2000
    assert errs["nystroem"] <= errs["exact"] + 3 * np.sqrt(errs["exact"] * (1 - errs["exact"]) / n) + 1e-3, errs


def test_model_round_trip_and_streaming_decision(tmp_path, run, fitted):
    r, F, d, xi, info = run
    model = fitted.model_
    save_model(model, tmp_path)
    back = load_model(tmp_path)
    assert back.features == model.features
    assert np.array_equal(back.predict(F, d), model.predict(F, d))
    # the one-sample path used at 1 kHz gives the same answers as the batch path
    idx = np.random.default_rng(1).choice(len(F), 300, replace=False)
    one = np.array([back.predict_one(F[i], int(d[i])) for i in idx])
    assert np.array_equal(one, model.predict(F[idx], d[idx]))
    obj = json.loads((tmp_path / "model.json").read_text())
    assert obj["format"] == MODEL_FORMAT and obj["checksum"].startswith("sha256:")


def test_tampered_or_wrong_version_model_is_rejected(tmp_path, fitted):
    save_model(fitted.model_, tmp_path)
    p = tmp_path / "model.json"
    obj = json.loads(p.read_text())
    obj["decisions"]["positive"]["intercept"] += 1.0
    p.write_text(json.dumps(obj))
    with pytest.raises(InputError, match="checksum"):
        load_model(tmp_path)
    obj["format"] = "jawgauge-stage-model/0"
    p.write_text(json.dumps(obj))
    with pytest.raises(InputError, match="format"):
        load_model(p)
    with pytest.raises(InputError):
        load_model(tmp_path / "missing")


# ------------------------------------------------ scikit-learn conventions
@pytest.mark.filterwarnings("ignore::sklearn.exceptions.SkipTestWarning")
def test_classifier_follows_the_sklearn_estimator_conventions(run):
    from sklearn.base import clone
    from sklearn.exceptions import NotFittedError
    from sklearn.utils.estimator_checks import check_estimator

    r, F, d, xi, info = run
    clf = StageClassifier(features=FEATURES, max_search_samples=800)
    with pytest.raises(NotFittedError):
        clf.predict(with_direction(F[:10], d[:10]))
    assert clone(clf).get_params() == clf.get_params()
    # the checks about the estimator's structure pass; those that fit generic data
    # (random labels, any number of columns, no direction column) cannot: the
    # classifier learns the stages ξ in {-1, 0, +1} from named features plus the direction
    results = {c["check_name"]: c["status"] for c in check_estimator(clf, on_fail=None)}
    structural = ("check_estimator_cloneable", "check_estimator_repr", "check_no_attributes_set_in_init", "check_estimators_unfitted",
                  "check_do_not_raise_errors_in_init_or_set_params", "check_mixin_order", "check_get_params_invariance", "check_set_params",
                  "check_parameters_default_constructible", "check_estimators_empty_data_messages", "check_fit1d", "check_complex_data",
                  "check_supervised_y_no_nan", "check_classifiers_regression_target", "check_requires_y_none")
    assert {name: results[name] for name in structural} == {name: "passed" for name in structural}
    with pytest.raises(ValueError, match="direction"):
        clf.fit(with_direction(F, np.full(len(F), 0.5)), xi)
    with pytest.raises(ValueError, match=f"{len(FEATURE_NAMES) + 1} columns"):
        clf.fit(F, xi)


def test_classifier_in_a_pipeline_under_cross_validation(run):
    from sklearn.model_selection import KFold, cross_val_score
    from sklearn.pipeline import Pipeline

    from jawgauge.control.features import CurrentFeatures

    r, F, d, xi, info = run
    X = np.column_stack([r.motor_current_A, r.motor_angle_deg, r.expected_deg])  # the raw drive streams
    pipe = Pipeline([("features", CurrentFeatures(with_direction=True)),
                     ("svm", StageClassifier(features=FEATURES, max_search_samples=1000, max_exact_samples=2000))])
    # contiguous folds: the features are computed per run of consecutive samples
    scores = cross_val_score(pipe, X, xi, cv=KFold(3))
    majority = max(np.mean(xi == s) for s in (-1, 0, 1))
    assert np.all(scores > 0.9) and np.all(scores > 2 * majority), (scores, majority)


def test_fit_is_idempotent_and_prediction_is_per_sample(run, fitted):
    import pickle

    from sklearn.base import clone

    r, F, d, xi, info = run
    keep = d != 0
    X = with_direction(F, d)
    pred = fitted.predict(X)
    again = clone(fitted).fit(with_direction(F[keep], d[keep]), xi[keep])
    assert np.array_equal(again.predict(X), pred)
    idx = np.random.default_rng(2).permutation(len(X))[:5000]
    assert np.array_equal(fitted.predict(X[idx]), pred[idx])  # subsets and order do not matter
    # scikit-learn's estimator contract (joblib hands estimators to worker processes); models on disk are JSON (save_model)
    assert np.array_equal(pickle.loads(pickle.dumps(fitted)).predict(X), pred)
    assert fitted.n_features_in_ == X.shape[1] and list(fitted.classes_) == [-1, 0, 1]
