"""scikit-learn's own estimator checks (a suite we did not write) on every estimator.

Each estimator is checked as scikit-learn sees it: a 2-D `X` is `(n_cases, n_timepoints)`, one
channel, as aeon reads it. Settings keep each fit short (few epochs); checks that cannot apply
are listed in EXPECTED_FAILED with the reason, and everything else must pass.

aeon's `check_estimator` does not apply: it takes only subclasses of aeon's `BaseAeonEstimator`
(it reads aeon's tags and `_create_test_instance`), and these estimators are scikit-learn
estimators that do not depend on aeon.
"""
import pytest
from sklearn.utils.estimator_checks import parametrize_with_checks

import touchstone as ts

FAST_DEEP = dict(epochs=20, batch_size=16, random_state=0)
ESTIMATORS = [
    ts.HaptrClassifier(**FAST_DEEP),
    ts.HaptrClassifier(variant="haptr", **FAST_DEEP),
    ts.TcnClassifier(**FAST_DEEP),
    ts.CnnRnnClassifier(**FAST_DEEP),
    ts.FusionClassifier(**FAST_DEEP),
    ts.StiffnessRegressor(architecture="cnn", epochs=3, batch_size=16, random_state=0),  # a million weights: 3 epochs
    ts.TcnRegressor(**FAST_DEEP),
    ts.RocketClassifier(random_state=0),
    ts.MiniRocketClassifier(random_state=0),
    ts.KnnDtwClassifier(),
    ts.RocketRegressor(random_state=0),
    ts.MiniRocketRegressor(random_state=0),
    ts.KnnDtwRegressor(),
    # Built from the registry (no hand-written class).
    ts.CnnSpectrogramClassifier(features="spectrogram:window=2,hop=1", **FAST_DEEP),  # frames that fit the checks' 2-10 step series
    ts.RocketPerChannelClassifier(random_state=0),
    ts.RocketPerChannelRegressor(random_state=0),
    ts.MiniRocketSoftmaxClassifier(random_state=0),
    ts.OneNnDtwClassifier(),
    ts.OneNnDtwRegressor(),
    ts.KnnDtwBandClassifier(),
    ts.KnnDtwBandRegressor(),
    ts.DecClustering(pretrain_epochs=2, max_steps=50, random_state=0),
    ts.KMeansClustering(random_state=0),
    ts.GaussianMixtureClustering(random_state=0),
    ts.BirchClustering(random_state=0),
    ts.AgglomerativeClustering(random_state=0),
    ts.WardClustering(random_state=0),
    ts.SpectralClustering(random_state=0),
]

# Why a check cannot pass, once per reason; EXPECTED_FAILED maps class name -> {check: reason}.
SHORT_FOR_MINIROCKET = (
    "MiniROCKET's kernels span 9 steps: the checks' data read as series are 1-10 steps long, which it refuses "
    "with a one-line error (as aeon and sktime do: 'zero pad shorter series')"
)
NOT_A_SERIES = (
    "the checks' data are independent features, read here as a 2-10 step series: {} does not reach the check's "
    "score floor on them (scikit-learn's poor_score case)"
)
NO_PER_CLASS_WEIGHTS = "class_weight takes 'balanced' (inverse class frequency) or None; the check's per-class dict is refused with a ValueError"
MINIROCKET_CHECKS = [
    "check_classifier_data_not_an_array", "check_classifiers_classes", "check_classifiers_train", "check_classifiers_train(readonly_memmap=True)",
    "check_classifiers_train(readonly_memmap=True,X_dtype=float32)", "check_dict_unchanged", "check_dont_overwrite_parameters", "check_estimators_dtypes",
    "check_estimators_fit_returns_self", "check_estimators_nan_inf", "check_estimators_overwrite_params", "check_estimators_pickle",
    "check_estimators_pickle(readonly_memmap=True)", "check_f_contiguous_array_estimator", "check_fit2d_1feature", "check_fit2d_predict1d",
    "check_fit_check_is_fitted", "check_fit_idempotent", "check_fit_score_takes_y", "check_methods_sample_order_invariance",
    "check_methods_subset_invariance", "check_n_features_in", "check_n_features_in_after_fitting", "check_pipeline_consistency",
    "check_positive_only_tag_during_fit", "check_readonly_memmap_input", "check_supervised_y_2d", "check_regressors_no_decision_function",
    "check_regressors_train", "check_regressors_train(readonly_memmap=True)", "check_regressors_train(readonly_memmap=True,X_dtype=float32)",
    "check_regressor_data_not_an_array", "check_regressors_int", "check_regressor_multioutput",
]
TRAIN_CHECKS = ["check_{}_train", "check_{}_train(readonly_memmap=True)", "check_{}_train(readonly_memmap=True,X_dtype=float32)"]


def _poor(kind, what):
    return {c.format(kind): NOT_A_SERIES.format(what) for c in TRAIN_CHECKS}


EXPECTED_FAILED = {
    "MiniRocketClassifier": {c: SHORT_FOR_MINIROCKET for c in MINIROCKET_CHECKS},
    # Its train and int checks use 10 features (a 10-step series, long enough): they pass.
    "MiniRocketRegressor": {c: SHORT_FOR_MINIROCKET for c in MINIROCKET_CHECKS if not c.startswith(("check_regressors_train", "check_regressors_int"))},
    "RocketClassifier": _poor("classifiers", "ROCKET (kernels of 7-11 steps, mostly over padding)"),
    "RocketPerChannelClassifier": _poor("classifiers", "ROCKET per channel (kernels of 7-11 steps, mostly over padding)"),
    "MiniRocketSoftmaxClassifier": {c: SHORT_FOR_MINIROCKET for c in MINIROCKET_CHECKS},
    "CnnSpectrogramClassifier": {
        **_poor("classifiers", "a CNN on 2-step spectrogram frames"),
        "check_class_weight_classifiers": NO_PER_CLASS_WEIGHTS,
        "check_fit2d_1feature": "a one-step series holds no spectrogram frame (2 steps at the least); refused with a one-line error",
    },
    "KnnDtwRegressor": _poor("regressors", "DTW (it warps the features' order away)"),
    "StiffnessRegressor": _poor("regressors", "the stiffness CNN in 3 epochs"),
    "TcnRegressor": _poor("regressors", "a TCN in 20 epochs"),
    **{name: {"check_class_weight_classifiers": NO_PER_CLASS_WEIGHTS} for name in ["HaptrClassifier", "TcnClassifier", "CnnRnnClassifier", "FusionClassifier"]},
}


def expected_failed(estimator):
    # Only the checks scikit-learn generates for this estimator (the lists above are shared).
    return EXPECTED_FAILED.get(type(estimator).__name__, {})


@parametrize_with_checks(ESTIMATORS, expected_failed_checks=expected_failed)
def test_scikit_learn_estimator_checks(estimator, check):
    check(estimator)
