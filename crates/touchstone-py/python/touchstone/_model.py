"""A trained deep model folder, predicted on the fast path, and its row-by-row stream."""
import os
import tempfile

import numpy as np

from . import _native
from ._arrays import as_series

MANIFEST, WEIGHTS = "model.json", "model.bpk"


class TrainedModel:
    """A model folder (`model.json` + `model.bpk`) as `touchstone train` writes it.

    `predict_proba` / `predict` run the Rust fast path (one call per batch; the GIL is released);
    `stream()` classifies rows as they arrive. Pickles as the folder's two files, byte for byte.
    """

    def __init__(self, native):
        self.native = native

    @property
    def class_names(self):
        return list(self.native.class_names)

    @property
    def channel_names(self):
        return list(self.native.channel_names)

    @property
    def name(self):
        return self.native.name

    @property
    def n_params(self):
        return self.native.n_params

    @property
    def seq_len(self):
        return self.native.seq_len

    def manifest(self):
        """`model.json` as a dict."""
        import json

        return json.loads(self.native.manifest_json())

    def predict_proba(self, X):
        """Class probabilities `(n_cases, n_classes)` (float32), columns in `class_names` order.
        `X` in aeon's layout; a float32 C-contiguous `(n, C, T)` array goes to Rust uncopied."""
        if not (isinstance(X, np.ndarray) and X.dtype == np.float32 and X.ndim == 3 and X.flags.c_contiguous):
            X = as_series(X)
        return self.native.predict_proba(X)

    def predict(self, X):
        """Class names (classifiers) or values in the target's units (regressors)."""
        X = as_series(X)
        if self.native.is_regression:
            return self.native.predict_values(X)
        return np.asarray(self.class_names, dtype=object)[np.argmax(self.native.predict_proba(X), axis=1)]

    def predict_values(self, X):
        return self.native.predict_values(as_series(X))

    def novelty_score(self, X):
        """Novelty scores `(n_cases,)`, higher for cases less like the training classes: each
        case's local outlier factor among the exemplar memory's windows, or the energy of the
        logits for a model without its memory (both in `novelty_parts`). Above
        `novelty_threshold` (calibrated at training on the validation split to a 5 % false-alarm
        rate) `touchstone predict` calls a case `unknown`."""
        return self.native.novelty_score(as_series(X))

    def novelty_parts(self, X):
        """The two candidates of `novelty_score`: `(energy, memory_distance)`, each `(n_cases,)`:
        the energy of the logits and the local outlier factor of each case's spectral signature
        among the exemplar memory's (NaN without the memory, or for a model calibrated before the
        factor). The score is the factor (`manifest()["novelty"]["score"]` `memory-lof`), or the
        energy alone."""
        return self.native.novelty_parts(as_series(X))

    @property
    def novelty_threshold(self):
        """The calibrated novelty threshold, or `None` (a regressor, a multi-label or classical
        model, a folder written before thresholds existed)."""
        return self.native.novelty_threshold

    def export_onnx(self, path, batch="dynamic"):
        """Writes the model as one ONNX graph (opset 17), as `touchstone export` does, and returns
        what it reads and writes. Its input `signal` holds raw rows, time-major:
        `(batch, seq_len, n_channels)` — `X.transpose(0, 2, 1)` of aeon's `(n, C, T)`; the
        standardiser (and any spectrogram front-end) is inside; a fusion model takes one input
        per modality instead (`input_channels` in the returned summary names their channels).
        Outputs: `probabilities` (classifiers, `class_names` order) or `value` (regressors, the
        target's units), and `modality_weights` for HAPTR2 and MoE fusion.
        `batch`: "dynamic" or 1."""
        with tempfile.TemporaryDirectory() as d:
            self.save(d)
            return export_onnx(d, path, batch)

    def latency_us(self, calls=1000):
        """Median single-case latency of the Rust fast path (µs), timed in Rust as the reports time it."""
        return self.native.latency_us(int(calls))

    def save(self, path):
        """Writes the folder; both files change together or not at all."""
        self.native.save(os.fspath(path))

    def stream(self, stride=1, novelty_window=None):
        """A `Stream` of rows (the model's channels in order), classified every `stride` rows once
        `seq_len` rows are held — as `touchstone predict --stream` does. `novelty_window`: the
        windows of the training stride the novelty score is smoothed over (up to 600; default
        10 for a model whose validation windows came in runs), or 1 for each window alone."""
        window = None if novelty_window is None else int(novelty_window)
        return Stream(self.native.stream(int(stride), window), self.class_names)

    def __reduce__(self):
        # The folder's files as bytes: model.json with model.bpk (deep) or model.safetensors.
        with tempfile.TemporaryDirectory() as d:
            self.save(d)
            files = {}
            for name in sorted(os.listdir(d)):
                path = os.path.join(d, name)
                if os.path.isfile(path):
                    with open(path, "rb") as f:
                        files[name] = f.read()
        return (_from_folder_files, (files,))

    def __repr__(self):
        return f"TrainedModel({self.name}, {len(self.channel_names)} channels, classes={self.class_names})"


def _from_folder_files(files):
    with tempfile.TemporaryDirectory() as d:
        for name, data in files.items():
            if os.path.basename(name) != name or name in (".", ".."):
                raise ValueError(f"pickled model file name {name!r}: expected a plain file name")
            with open(os.path.join(d, name), "wb") as f:
                f.write(data)
        return TrainedModel(_native.Model.load(d))


def _from_files(manifest, weights):
    """Pickles written before the folder's files were kept by name (a deep model's two files)."""
    return _from_folder_files({MANIFEST: manifest, WEIGHTS: weights})


def export_onnx(model_dir, out, batch="dynamic"):
    """Exports the model folder `model_dir` (as `touchstone train` writes it) as an ONNX graph at
    `out`: `touchstone export --model DIR --out FILE.onnx --batch 1|dynamic`. Returns what the
    graph reads and writes (inputs, outputs with shapes, channel and class names)."""
    import json

    return json.loads(_native.export_onnx(os.fspath(model_dir), os.fspath(out), str(batch)))


def load_model(path):
    """Loads a model folder written by `touchstone train` / `cv` or by an estimator's `save`."""
    return TrainedModel(_native.Model.load(os.fspath(path)))


class Stream:
    """Rows in, a prediction out every `stride` rows: for an `rclpy` subscription callback.

    >>> s = model.stream(stride=10)
    >>> p = s.push(row)            # None until a window is due
    >>> if p: print(p["class"], p["probabilities"])
    """

    def __init__(self, native, class_names):
        self._native = native
        self._class_names = class_names

    @property
    def channel_names(self):
        return list(self._native.channel_names)

    @property
    def novelty_window(self):
        """Windows of the training stride the novelty score is smoothed over at most (1: each
        window alone)."""
        return self._native.novelty_window

    def push(self, row):
        """One raw row; returns `{"class", "class_index", "probabilities", "novelty", "unknown",
        "novelty_windows"}` when a window is due: `class` is the most probable known class,
        `novelty` the novelty score (`None` for a model without one), smoothed over the last
        `novelty_windows` windows of the training stride (1: the window's own), and `unknown`
        whether it is above the model's threshold (where `touchstone predict`
        prints the class `unknown`)."""
        out = self._native.push(np.ascontiguousarray(row, dtype=np.float32).reshape(-1))
        if out is None:
            return None
        k, p, novelty, unknown, windows = out
        return {
            "class": self._class_names[k],
            "class_index": k,
            "probabilities": np.asarray(p, dtype=np.float32),
            "novelty": novelty,
            "unknown": unknown,
            "novelty_windows": windows,
        }
