"""scikit-learn's own estimator checks (a suite we did not write) on every estimator.

Each estimator is checked as scikit-learn sees it: a 2-D `X` is `(n_cases, n_timepoints)`, one
channel, as aeon reads it. Settings keep each fit short (few epochs); checks that cannot apply
are listed in EXPECTED_FAILED with the reason, and everything else must pass.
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
    ts.StiffnessRegressor(architecture="cnn", **FAST_DEEP),
    ts.TcnRegressor(**FAST_DEEP),
    ts.RocketClassifier(random_state=0),
    ts.MiniRocketClassifier(random_state=0),
    ts.KnnDtwClassifier(),
    ts.RocketRegressor(random_state=0),
    ts.MiniRocketRegressor(random_state=0),
    ts.KnnDtwRegressor(),
    ts.DecClustering(pretrain_epochs=2, max_steps=50, random_state=0),
    ts.KMeansClustering(random_state=0),
    ts.GaussianMixtureClustering(random_state=0),
    ts.BirchClustering(random_state=0),
    ts.AgglomerativeClustering(random_state=0),
    ts.WardClustering(random_state=0),
    ts.SpectralClustering(random_state=0),
]

# estimator class name -> {check name: why it cannot pass}
EXPECTED_FAILED = {}


def expected_failed(estimator):
    return EXPECTED_FAILED.get(type(estimator).__name__, {})


@parametrize_with_checks(ESTIMATORS, expected_failed_checks=expected_failed)
def test_scikit_learn_estimator_checks(estimator, check):
    check(estimator)
