"""Data specs (`FORMAT:PATH?key=value`, every format the CLI reads) into numpy arrays."""
import numpy as np

from . import _native


class Dataset:
    """A loaded data spec.

    X : `(n_cases, n_channels, n_timepoints)` float32, or a list of `(n_channels, n_timepoints_i)`
        arrays when lengths differ (aeon's unequal-length layout).
    y : class names per case (classification), float targets (regression), or a `(n, n_labels)`
        0/1 array (multi-label).
    split : 0 (train) / 1 (test) per case where the data has its own split, else None.
    groups : group (run, trial, partition) per case where the data has groups, else None.
    class_names, channel_names, modalities (`[(name, [channels])]`), task, name.
    """

    def __init__(self, d):
        self.X = d["X"]
        self.class_names = list(d["class_names"])
        self.channel_names = list(d["channel_names"])
        self.task = d["task"]
        self.modalities = [(m, list(c)) for m, c in d["modalities"]]
        self.name = d["name"]
        y = d["y"]
        self.y = np.asarray(self.class_names)[y] if self.task == "classification" else y
        self.split = d.get("split")
        self.groups = np.asarray(d["groups"]) if "groups" in d else None

    def train_test(self):
        """`(X_train, y_train, X_test, y_test)` of the data's own split."""
        if self.split is None:
            raise ValueError(f"{self.name} has no own train/test split")
        tr, te = np.flatnonzero(self.split == 0), np.flatnonzero(self.split == 1)
        pick = (lambda idx: self.X[idx]) if isinstance(self.X, np.ndarray) else (lambda idx: [self.X[i] for i in idx])
        return pick(tr), self.y[tr], pick(te), self.y[te]

    def __len__(self):
        return len(self.y)

    def __repr__(self):
        shape = self.X.shape if isinstance(self.X, np.ndarray) else f"{len(self.X)} cases of unequal length"
        return f"Dataset({self.name!r}, X {shape}, {self.task}, {len(self.class_names)} classes)"


def load(spec):
    """Loads a data spec as `touchstone inspect SPEC` reads it: `ts:`, `npz:`, `vulpi:`, `rosbag:`, ..."""
    return Dataset(_native.load(str(spec)))
