"""Touchstone: haptic robot perception — terrain, stiffness and tactile models in Rust, with
scikit-learn estimators over them.

    import touchstone
    ds = touchstone.load("ts:../shared/data/BasicMotions")
    X_train, y_train, X_test, y_test = ds.train_test()
    clf = touchstone.HaptrClassifier(modalities="acc:0-2,gyro:3-5", random_state=0).fit(X_train, y_train)
    clf.score(X_test, y_test)
"""
from ._native import __version__
from ._data import Dataset, load
from ._model import Stream, TrainedModel, export_onnx, load_model
from ._experiments import EXPERIMENTS as _EXPERIMENTS, methods

# One function per Rust experiment (`train`, `evaluate`, `cv`, `compare`, ...), generated from
# the experiment table with the Rust defaults.
globals().update(_EXPERIMENTS)
# The estimators import scikit-learn (a second or more): loaded on first use, so a robot's node
# that only loads a model and predicts pays for numpy and the extension alone.
from ._registry import class_names as _registered_classes

# One estimator per registered method (derived from the Rust registry), then the clusterers.
_ESTIMATORS = [
    *_registered_classes(),
    "DecClustering", "KMeansClustering", "GaussianMixtureClustering", "BirchClustering", "AgglomerativeClustering", "WardClustering",
    "SpectralClustering",
]


def __getattr__(name):
    if name in _ESTIMATORS:
        from . import _estimators

        return getattr(_estimators, name)
    raise AttributeError(f"module 'touchstone' has no attribute {name!r}")


def __dir__():
    return sorted(list(globals()) + _ESTIMATORS)


__all__ = ["__version__", "Dataset", "load", "TrainedModel", "Stream", "load_model", "export_onnx", *_EXPERIMENTS, "methods", *_ESTIMATORS]
