"""scikit-learn estimators over Touchstone's Rust models.

Every estimator takes aeon's layout (see `_arrays`), is configured by keyword arguments only
(`get_params` / `set_params`, `clone`), learns in `fit` and keeps what it learned in attributes
ending in `_`. Training and prediction run in Rust with the GIL released: the deep models
through the same library call as `touchstone train` (so the same data and seed give the same
model files), the classical ones through the same registry as `touchstone compare`.
"""
import json
import os

import numpy as np
from sklearn.base import BaseEstimator, ClassifierMixin, ClusterMixin, RegressorMixin
from sklearn.utils.multiclass import check_classification_targets
from sklearn.exceptions import NotFittedError
from sklearn.utils.validation import column_or_1d

from . import _experiments, _native
from ._arrays import as_series, n_cases, n_channels
from . import _registry
from ._model import TrainedModel



# The defaults every estimator parameter below takes: the Rust ones, never spelled here.
TRAIN_DEFAULTS = _experiments.DEFAULTS["train"]
COMPARE_DEFAULTS = _experiments.DEFAULTS["compare"]
CLUSTER_DEFAULTS = _experiments.DEFAULTS["cluster"]
DEFAULT_SEED = TRAIN_DEFAULTS["seed"]  # the CLI's default --seed, used when random_state is None


def _seed(random_state, default=DEFAULT_SEED):
    """A 64-bit seed: an int as given, None as the CLI's default, a RandomState drawn from."""
    if random_state is None:
        return default
    if isinstance(random_state, (int, np.integer)):
        return int(random_state) % (1 << 64)
    if isinstance(random_state, np.random.RandomState):
        return int(random_state.randint(0, 2**31 - 1))
    raise ValueError(f"random_state: expected None, an int or a numpy RandomState, got {random_state!r}")


def _features(est, X_raw, reset):
    """Records (fit) or checks (predict) the width of the input: channels of a 3-D `X`, time
    points of a 2-D one, as scikit-learn's `n_features_in_`."""
    width = None
    if hasattr(X_raw, "shape") and len(X_raw.shape) >= 2:
        width = X_raw.shape[1]
    elif isinstance(X_raw, (list, tuple)) and X_raw and hasattr(X_raw[0], "shape") and len(X_raw[0].shape) == 2:
        width = X_raw[0].shape[0]
    if reset:
        if width is not None:
            est.n_features_in_ = int(width)
        return
    want = getattr(est, "n_features_in_", None)
    if want is not None and width is not None and width != want:
        raise ValueError(f"X has {width} features, but {type(est).__name__} is expecting {want} features as input.")


def _fitted(est, attribute):
    """scikit-learn's `check_is_fitted` for the one attribute fit sets (it inspects every
    attribute, which costs more than a prediction on one case)."""
    if not hasattr(est, attribute):
        raise NotFittedError(f"This {type(est).__name__} instance is not fitted yet. Call 'fit' with appropriate arguments before using this estimator.")


def _series_for(est, X, attribute):
    """`X` as series for a fitted estimator (`attribute` is what fit set), its width checked."""
    _fitted(est, attribute)
    series = as_series(X)
    _features(est, X, reset=False)
    return series


def _checked(X, y, real=False):
    """`X` as series and `y` as a 1-D array of as many entries (real: finite floats)."""
    X = as_series(X)
    y = column_or_1d(np.asarray(y, dtype=np.float64) if real else np.asarray(y), warn=True)
    if real and not np.all(np.isfinite(y)):
        raise ValueError("Input y contains NaN or infinity.")
    if n_cases(X) != len(y):
        raise ValueError(f"X has {n_cases(X)} cases but y has {len(y)} entries")
    return X, y


def _classes(est, X, y):
    """Checked `X` and labels: sets `classes_` (sorted, as scikit-learn orders them) and returns
    `(X as given, X as series, class index per case, class names)`."""
    X_raw, X, y = X, *_checked(X, y)
    check_classification_targets(y)
    est.classes_, idx = np.unique(y, return_inverse=True)
    return X_raw, X, idx.astype(np.int64), [str(c) for c in est.classes_]


def _modalities(modalities, channels):
    """`{"name": [channel, ...]}`, `[(name, [channels])]` or `"acc:0-2,gyro:3-5"` → pairs."""
    if modalities is None:
        return []
    if isinstance(modalities, str):
        out = []
        for part in filter(None, modalities.split(",")):
            name, _, rng = part.partition(":")
            a, _, b = rng.partition("-")
            out.append((name, list(range(int(a), int(b or a) + 1))))
        return out
    items = modalities.items() if isinstance(modalities, dict) else modalities
    out = []
    for name, chans in items:
        idx = [channels.index(c) if isinstance(c, str) else int(c) for c in chans]
        out.append((str(name), idx))
    return out


def _series_tags(tags):
    """Tags every estimator here shares: `X` may be 3-D, aeon's `(n_cases, n_channels,
    n_timepoints)` (a 2-D `X` is one channel)."""
    tags.input_tags.three_d_array = True
    return tags


def _with_params(cls):
    """Gives `cls` an `__init__(self, *, name=default, ...)` of plain assignments for the
    `(name, default)` pairs in `cls._params`: scikit-learn reads an estimator's parameters from
    its constructor's signature and wants nothing else done there, so one generated constructor
    serves every estimator instead of fifteen hand-written copies."""
    args = ", ".join(f"{name}={default!r}" for name, default in cls._params)
    body = "".join(f"    self.{name} = {name}\n" for name, _ in cls._params) or "    pass\n"
    ns = {}
    exec(f"def __init__(self, {args}):\n{body}", ns)  # noqa: S102 (assignments only)
    ns["__init__"].__qualname__ = f"{cls.__name__}.__init__"
    cls.__init__ = ns["__init__"]
    return cls


# `train`'s options as estimator parameters: the parameter -> the Rust option it sets (None:
# chosen from the data, as the CLI does). `random_state` sets `seed`, `class_weight`
# `no_class_weights`.
TRAIN_OPTIONS = {"epochs": "epochs", "batch_size": "batch_size", "learning_rate": "lr", "patience": "patience", "dropout": "dropout",
                 "weight_decay": "weight_decay", "augment": "augment", "engine": "engine", "features": "features", "keep_epoch": "keep_epoch",
                 "exemplars": "exemplars", "false_alarm_rate": "false_alarm_rate"}
TRAIN = [(p, TRAIN_DEFAULTS[o]) for p, o in TRAIN_OPTIONS.items()] + [("channel_names", None), ("random_state", None), ("verbose", False)]
# `adapt`'s options as the deep classifiers' parameters, read by `partial_fit` after the first
# call: the parameter -> the Rust `AdaptOptions` field (None: its default).
ADAPT_OPTIONS = {"adapt_epochs": "epochs", "adapt_learning_rate": "lr", "adapt_distill": "distill", "adapt_anchor": "anchor",
                 "adapt_val_fraction": "val_fraction"}
CLASSIFY = [("class_weight", "balanced")] + [(p, None) for p in ADAPT_OPTIONS]

class _Deep(BaseEstimator):
    """What the deep estimators share: `train`'s options as parameters, a `TrainedModel`."""

    def __sklearn_tags__(self):
        return _series_tags(super().__sklearn_tags__())

    _family = None  # the registry's name stem, e.g. "tcn"

    def _model_name(self):
        return f"{self._family}-{self.size}"

    def _options(self):
        o = {option: getattr(self, p) for p, option in TRAIN_OPTIONS.items()}
        o.update({"model": self._model_name(), "seed": _seed(self.random_state), "latency_calls": 1})
        weight = getattr(self, "class_weight", "balanced")
        if weight is None:
            o["no_class_weights"] = True
        elif not (isinstance(weight, str) and weight == "balanced"):
            raise ValueError(f"class_weight: expected 'balanced' (inverse class frequency) or None, got {weight!r}; per-class weights are not supported")
        return o

    def _fit(self, X_raw, X, y, classes, groups=None):
        _features(self, X_raw, reset=True)
        channels = list(self.channel_names) if self.channel_names is not None else None
        if channels is not None and len(channels) != n_channels(X):
            raise ValueError(f"channel_names: {len(channels)} names for {n_channels(X)} channels")
        mods = _modalities(self.modalities, channels or [f"ch_{i}" for i in range(n_channels(X))])
        native = _native.fit_deep(X, y, classes, channels, mods, json.dumps(self._options()), bool(self.verbose), _groups(groups, n_cases(X)))
        self.model_ = TrainedModel(native)
        self.n_params_ = native.n_params
        return self

    def save(self, path):
        """Writes the model folder (`model.json` + `model.bpk`), the one `touchstone predict` reads."""
        _fitted(self, "model_")
        self.model_.save(path)

    def _series(self, X):
        return _series_for(self, X, "model_")


def _groups(groups, n):
    """`groups` (one recording / run / partition id per case, as scikit-learn's `GroupKFold`
    takes them) as strings, or None."""
    if groups is None:
        return None
    groups = column_or_1d(np.asarray(groups))
    if len(groups) != n:
        raise ValueError(f"groups has {len(groups)} entries but X has {n} cases")
    return [str(g) for g in groups.tolist()]


class _DeepClassifier(ClassifierMixin, _Deep):
    def fit(self, X, y, groups=None):
        """Trains on `X` (`(n_cases, n_channels, n_timepoints)`) and labels `y`. `groups` (one
        recording id per case, optional) keeps each recording on one side of the validation
        split the epoch and the novelty threshold are chosen on, as `touchstone train` does with
        a data spec's groups: overlapping windows of one recording on both sides make both
        optimistic."""
        return self._fit(*_classes(self, X, y), groups=groups)

    def partial_fit(self, X, y, classes=None, groups=None):
        """Continues training on `X`, `y` (scikit-learn's incremental convention).

        The first call fits as `fit` does; `classes`, when given, lists every class the model
        knows (`y` must lie in it). Each later call adapts the fitted model as `touchstone adapt`
        does: labels it does not know are appended to `classes_` (the output head grows), and the
        exemplar memory kept from the first training is replayed beside the new cases (and the
        fitted model distilled onto it), so the known classes are not forgotten. The standardiser and any front-end stay the first
        fit's; the novelty threshold is recalibrated. Deterministic for a `random_state`. The
        `adapt_*` parameters set the adaptation as `touchstone adapt`'s flags do: `adapt_epochs`
        (`--epochs`; None: about 3,000 optimiser steps), `adapt_learning_rate` (`--lr`; None:
        twice the fit's), `adapt_distill` (`--distill`; None: 1, 0 for none), `adapt_anchor`
        (`--anchor`; None: 0) and `adapt_val_fraction` (`--val-fraction`; None: 0.15).
        """
        if not hasattr(self, "model_"):
            if classes is None:
                return self.fit(X, y, groups=groups)
            X_raw, X, y = X, *_checked(X, y)
            check_classification_targets(y)
            self.classes_ = np.unique(np.asarray(classes))
            unknown = np.setdiff1d(np.unique(y), self.classes_)
            if unknown.size:
                raise ValueError(f"y holds {unknown.tolist()}, which are not in classes={self.classes_.tolist()}")
            idx = np.searchsorted(self.classes_, y).astype(np.int64)
            return self._fit(X_raw, X, idx, [str(c) for c in self.classes_], groups=groups)
        X_raw, X, y = X, *_checked(X, y)
        check_classification_targets(y)
        _features(self, X_raw, reset=False)
        new = np.setdiff1d(np.unique(y), self.classes_)
        names = np.concatenate([self.classes_, new]) if new.size else self.classes_
        index = {c: i for i, c in enumerate(names.tolist())}
        idx = np.asarray([index[c] for c in y.tolist()], dtype=np.int64)
        options = {"seed": _seed(self.random_state)}
        options.update({o: getattr(self, p) for p, o in ADAPT_OPTIONS.items() if getattr(self, p, None) is not None})
        native = _native.adapt_deep(self.model_.native, X, idx, [str(c) for c in names], json.dumps(options), bool(self.verbose), _groups(groups, n_cases(X)))
        self.model_ = TrainedModel(native)
        self.classes_ = names
        self.n_params_ = native.n_params
        return self

    def predict_proba(self, X):
        """Class probabilities `(n_cases, n_classes)`, columns in `classes_` order (fast path)."""
        X = self._series(X)
        return self.model_.predict_proba(X).astype(np.float64)

    def predict(self, X):
        k = np.argmax(self.predict_proba(X), axis=1)
        return self.classes_[k]

    def novelty_score(self, X):
        """Novelty scores `(n_cases,)` (higher is less like the training classes: the local outlier
        factor of each case among the exemplar memory's windows, else the energy of the logits;
        both in `self.model_.novelty_parts`); `self.model_.novelty_threshold` is the calibrated
        threshold."""
        return self.model_.novelty_score(self._series(X)).astype(np.float64)


class _Regressor(RegressorMixin):
    """`fit` / `predict` of every regressor: real targets in, values in the target's units out."""

    def fit(self, X, y):
        """Trains on `X` and real targets `y`."""
        X_raw, X, y = X, *_checked(X, y, real=True)
        return self._fit(X_raw, X, y, [])

    def predict(self, X):
        return self._values(self._series(X))


class _DeepRegressor(_Regressor, _Deep):
    def _values(self, X):
        return self.model_.predict_values(X)


_TRAIN_PARAMS = """
    epochs, batch_size, learning_rate, patience, dropout, weight_decay : as `touchstone train`'s
        flags; None chooses from the data as the CLI does.
    augment : str or None, `none` or `shift=F,scale=F,noise=F,degrade=F` (default: the CLI's).
    engine : `fast` (default; HAPTR / HAPTR2 train on the fast CPU engine, other models on burn)
        or `burn`, as `touchstone train --engine`.
    features : str or None, a front-end before the network, as `touchstone train --features`
        (e.g. `spectrogram:window=20,hop=10,taper=hamming`, in steps: arrays carry no sampling
        rate, so frames given in seconds are refused and the 0.4 s / 0.2 s defaults are taken as
        20 / 10 steps); kept in the model, so `predict` and `Stream` take raw time steps.
    keep_epoch : `best` (lowest validation loss, default) or `last`, as `--keep-epoch`.
    exemplars : windows per class kept in the model's exemplar memory, which `partial_fit`
        replays (classifiers; 0 keeps none, and `partial_fit` after `fit` is then refused).
    false_alarm_rate : the share of known windows (the validation split's) the novelty threshold
        lets through as `unknown`, in (0, 1) (classifiers; default 0.05), as
        `--false-alarm-rate`: higher catches more unknown input and raises more false alarms.
    channel_names : list of str, names recorded in the model (default `ch_0`, `ch_1`, ...).
    random_state : int, RandomState or None (None: the CLI's default seed, 42).
    verbose : bool, draw training progress.
"""


@_with_params
class HaptrClassifier(_DeepClassifier):
    __doc__ = (
        """Haptic Transformer (HAPTR) or HAPTR2 with the Modality Attention Layer.

    Parameters
    ----------
    variant : "haptr2" (default) or "haptr".
    size : "light" (default), "base" or "large".
    modalities : channel groups HAPTR2 weighs, as `{"acc": [0, 1, 2], "gyro": [3, 4, 5]}`,
        `[(name, channels)]` or `"acc:0-2,gyro:3-5"` (default: all channels form one).
    class_weight : "balanced" (inverse-frequency loss weights, the default) or None.
    adapt_epochs, adapt_learning_rate, adapt_distill, adapt_anchor, adapt_val_fraction : how
        `partial_fit` adapts a fitted model (None: `touchstone adapt`'s defaults; see there).
"""
        + _TRAIN_PARAMS
    )

    _params = [("variant", "haptr2"), ("size", "light"), ("modalities", None)] + CLASSIFY + TRAIN

    def _model_name(self):
        if self.variant not in ("haptr", "haptr2"):
            raise ValueError(f"variant: expected 'haptr' or 'haptr2', got {self.variant!r}")
        return f"{self.variant}-{self.size}"

    def modality_weights(self, x):
        """HAPTR2's per-step weights of each modality `(n_timepoints, n_modalities)` for one case."""
        x = self._series(x)
        w = self.model_.native.modality_weights(x)
        return None if w is None else np.asarray(w)


def _simple(name, family, base, doc, params):
    """A deep estimator of the registry family `family` (`family-size` where it has sizes)."""
    attrs = {"__doc__": doc + _TRAIN_PARAMS, "_family": family, "_params": params, "__module__": __name__}
    if not any(p == "size" for p, _ in params):
        attrs["_model_name"] = lambda self: family
    return _with_params(type(name, (base,), attrs))


TcnClassifier = _simple("TcnClassifier", "tcn", _DeepClassifier, "Temporal convolutional network (size light, base or large).\n", [("size", "light"), ("modalities", None)] + CLASSIFY + TRAIN)
CnnRnnClassifier = _simple("CnnRnnClassifier", "cnn-rnn", _DeepClassifier, "Convolutions then an LSTM.\n", [("modalities", None)] + CLASSIFY + TRAIN)
TcnRegressor = _simple("TcnRegressor", "tcn", _DeepRegressor, "TCN with one real output (size light, base or large).\n", [("size", "light"), ("modalities", None)] + TRAIN)


@_with_params
class FusionClassifier(_DeepClassifier):
    __doc__ = (
        """One encoder per modality, fused late (summed logits), by a gate (moe), mid (concatenated
    latents) or by low-rank multimodal fusion (lmf).

    Parameters
    ----------
    fusion : "mid" (default), "late", "moe" or "lmf".
    modalities : the channel groups, as for `HaptrClassifier` (needed: one encoder each).
    class_weight : "balanced" (default) or None.
"""
        + _TRAIN_PARAMS
    )

    _params = [("fusion", "mid"), ("modalities", None)] + CLASSIFY + TRAIN

    def _model_name(self):
        return f"fusion-{self.fusion}"


@_with_params
class StiffnessRegressor(_DeepRegressor):
    __doc__ = (
        """The stiffness regressors of the soft-gripper study: 1-D convolutions (`cnn`), then an LSTM
    (`cnn-lstm`) or a bidirectional LSTM (`cnn-bilstm`).

    Parameters
    ----------
    architecture : "cnn-lstm" (default), "cnn" or "cnn-bilstm".
"""
        + _TRAIN_PARAMS
    )

    _params = [("architecture", "cnn-lstm"), ("modalities", None)] + TRAIN

    def _model_name(self):
        return self.architecture


class _Classical(BaseEstimator):
    """ROCKET, MiniROCKET and KNN-DTW from the method registry (`touchstone compare` fits the same).

    Fitted state lives in Rust, as the `model.json` + `model.safetensors` of a `train --model`
    folder; a pickle carries exactly those (no training arrays), and unpickling reads them back
    without fitting. `save(path)` writes the folder, which `load_model` and the CLI read.
    """

    _method = None

    def __sklearn_tags__(self):
        return _series_tags(super().__sklearn_tags__())

    def _name(self):
        return self._method

    def _fit(self, X_raw, X, y, classes):
        _features(self, X_raw, reset=True)
        self.fitted_ = _native.fit_classical(self._name(), X, y, classes, _seed(self.random_state, COMPARE_DEFAULTS["seed"]), bool(self.raw))
        self.n_params_ = self.fitted_.n_params
        return self

    def _series(self, X):
        return _series_for(self, X, "fitted_")

    def save(self, path):
        """Writes the fitted model as a model folder (`touchstone predict --model PATH` reads it)."""
        self.fitted_.save(os.fspath(path))

    def __getstate__(self):
        state = self.__dict__.copy()
        fitted = state.pop("fitted_", None)
        if fitted is not None:
            state["_fitted_parts"] = fitted.to_parts()
        return state

    def __setstate__(self, state):
        state = dict(state)
        parts = state.pop("_fitted_parts", None)
        self.__dict__.update(state)
        if parts is not None:
            self.fitted_ = _native.Classical.from_parts(*parts)
        elif "_fit_args" in state:
            # A pickle of an earlier version holds the training arrays: refit them (deterministic).
            X, y, classes = self.__dict__.pop("_fit_args")
            self._fit(X, X, y, classes)


class _ClassicalClassifier(ClassifierMixin, _Classical):
    def fit(self, X, y):
        X_raw, X, idx, names = _classes(self, X, y)
        if len(names) < 2:
            raise ValueError(f"only 1 class in y ({names[0]!r}): classification needs at least two classes")
        return self._fit(X_raw, X, idx, names)

    def predict(self, X):
        X = self._series(X)
        k = self.fitted_.predict(X)
        return self.classes_[k]

    def predict_proba(self, X):
        """Class probabilities: one-hot rows of `predict` for the ridge and KNN-DTW (a ridge or a
        neighbour vote decides one class, as aeon's ROCKET classifiers' `predict_proba` does), the
        softmax head's probabilities for `minirocket-softmax`."""
        X = self._series(X)
        return np.asarray(self.fitted_.predict_proba(X), dtype=np.float64)


class _ClassicalRegressor(_Regressor, _Classical):
    def _values(self, X):
        return self.fitted_.predict(X)


def _classical(name, base, method, doc, seeded=True):
    full = doc + "\n\n    raw : bool, fit on the recordings as given (as aeon and the UCR/UEA figures) instead of per-channel standardised inputs.\n"
    if seeded:
        full += "    random_state : int, RandomState or None (None: the CLI's default seed, 42).\n"
    else:
        full += "    random_state : accepted like every estimator's, and unused: the method draws nothing at random.\n"
    params = [("raw", COMPARE_DEFAULTS["raw"]), ("random_state", None)]
    return _with_params(type(name, (base,), {"__doc__": full, "_method": method, "_params": params, "__module__": __name__}))


RocketClassifier = _classical("RocketClassifier", _ClassicalClassifier, "rocket", "ROCKET: 10,000 random convolution kernels, ridge classifier (the softmax head trained by Adam above 10,000 series).")
MiniRocketClassifier = _classical("MiniRocketClassifier", _ClassicalClassifier, "minirocket", "MiniROCKET: ~10,000 features, ridge classifier (the softmax head trained by Adam above 10,000 series).")
KnnDtwClassifier = _classical("KnnDtwClassifier", _ClassicalClassifier, "knn-dtw", "k = 3 nearest neighbours by DTW, full window.", seeded=False)
RocketRegressor = _classical("RocketRegressor", _ClassicalRegressor, "rocket", "ROCKET features, ridge regression.")
MiniRocketRegressor = _classical("MiniRocketRegressor", _ClassicalRegressor, "minirocket", "MiniROCKET features, ridge regression.")
KnnDtwRegressor = _classical("KnnDtwRegressor", _ClassicalRegressor, "knn-dtw", "Mean target of the k = 3 nearest neighbours by DTW.", seeded=False)


def _from_registry():
    """An estimator for every registered method that no class above covers, built from the
    registry's row: deep models train through `fit_deep` with `train`'s options, classical ones
    through `fit_classical`. The DTW methods draw nothing at random."""
    made = {}
    for cls, method, kind, help_, classes in _registry.registered():
        if cls in globals() or cls in made:
            continue
        if kind == "deep":
            base = _DeepClassifier if classes else _DeepRegressor
            params = [("modalities", None)] + (CLASSIFY if classes else []) + TRAIN
            made[cls] = _simple(cls, method, base, f"`{method}`: {help_}.\n", params)
        else:
            base = _ClassicalClassifier if classes else _ClassicalRegressor
            made[cls] = _classical(cls, base, method, f"`{method}`: {help_}.", seeded=_native.is_seeded(method))
    return made


globals().update(_from_registry())


class _Clusterer(ClusterMixin, BaseEstimator):
    """The `touchstone cluster` methods: inputs standardised as the CLI scales them."""

    def __sklearn_tags__(self):
        return _series_tags(super().__sklearn_tags__())

    _method = None

    def _name(self):
        return self._method

    def _options(self):
        return {"seed": _seed(self.random_state, CLUSTER_DEFAULTS["seed"])}

    def fit(self, X, y=None):
        X_raw = X
        X = as_series(X)
        _features(self, X_raw, reset=True)
        if isinstance(X, list):
            raise ValueError("clustering needs cases of one length")
        n = n_cases(X)
        if self.n_clusters < 1 or self.n_clusters > n:
            raise ValueError(f"n_clusters={self.n_clusters}: expected 1 to n_samples={n}")
        if self.n_clusters == 1:
            # One cluster holds everything; the methods need two or more to have anything to do.
            self.labels_ = np.zeros(n, dtype=np.int64)
            return self
        options = self._options()
        if self._name() == "spectral":
            # The CLI's 10-nearest-neighbour graph, on fewer neighbours when there are few cases.
            options["affinity"] = f"knn:{min(10, n - 1)}"
        self.labels_ = _native.cluster(self._name(), X, int(self.n_clusters), json.dumps(options))
        return self

    def fit_predict(self, X, y=None):
        return self.fit(X).labels_


def _clusterer(name, method, doc):
    full = doc + "\n\n    n_clusters : int (default 8).\n    random_state : int or None.\n"
    return _with_params(type(name, (_Clusterer,), {"__doc__": full, "_method": method, "_params": [("n_clusters", 8), ("random_state", None)], "__module__": __name__}))


@_with_params
class DecClustering(_Clusterer):
    """Deep Embedded Clustering: an autoencoder's latent space (`latent=True`, the default) or
    the scaled signals themselves, refined by DEC's self-training.

    n_clusters : int (default 8).
    latent : bool, cluster in a learned latent space.
    pretrain_epochs, batch_size, max_steps : DEC's schedule (None: the CLI's defaults).
    random_state : int or None.
    """

    _params = [("n_clusters", 8), ("latent", True), ("pretrain_epochs", None), ("batch_size", None), ("max_steps", None), ("random_state", None)]

    def _name(self):
        return "dec-latent" if self.latent else "dec-raw"

    def _options(self):
        return {"seed": _seed(self.random_state, CLUSTER_DEFAULTS["seed"]), "dec_pretrain_epochs": self.pretrain_epochs, "dec_batch": self.batch_size, "dec_max_steps": self.max_steps}


KMeansClustering = _clusterer("KMeansClustering", "kmeans", "k-means (k-means++ initialisation, several restarts).")
GaussianMixtureClustering = _clusterer("GaussianMixtureClustering", "gmm", "A Gaussian mixture fitted by EM.")
BirchClustering = _clusterer("BirchClustering", "birch", "BIRCH: a clustering-feature tree, its leaves grouped.")
AgglomerativeClustering = _clusterer("AgglomerativeClustering", "agglomerative", "Agglomerative clustering, average linkage.")
WardClustering = _clusterer("WardClustering", "ward", "Agglomerative clustering, Ward linkage.")
SpectralClustering = _clusterer("SpectralClustering", "spectral", "Spectral clustering on a 10-nearest-neighbour graph.")
