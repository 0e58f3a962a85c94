"""Series in aeon's layout, checked once and handed to Rust as float32.

`X` is `(n_cases, n_channels, n_timepoints)`, a 2-D `(n_cases, n_timepoints)` array (one
channel, as aeon reads it), or a list of `(n_channels, n_timepoints_i)` arrays of unequal
lengths. Whatever scikit-learn's `check_array` refuses (sparse, complex, NaN, empty) is refused
here with its message.
"""
import numpy as np


def as_series(X, *, name="X"):
    """`X` as a C-contiguous float32 `(n, C, T)` array, or a list of `(C, T_i)` arrays."""
    if isinstance(X, np.ndarray) and X.dtype == np.float32 and X.ndim == 3 and X.flags.c_contiguous and X.size and np.isfinite(X).all():
        return X  # already what Rust reads: skip check_array (a few hundred µs per call)
    from sklearn.utils.validation import check_array  # here: importing scikit-learn takes a second

    if isinstance(X, (list, tuple)) and len(X) > 0 and all(hasattr(x, "shape") or isinstance(x, (list, tuple)) for x in X):
        arrays = [np.asarray(x) for x in X]
        if any(a.ndim == 2 for a in arrays) or len({a.shape for a in arrays}) > 1:
            out = []
            for i, a in enumerate(arrays):
                a = check_array(a, dtype=np.float32, ensure_2d=False, ensure_min_samples=1, input_name=f"{name}[{i}]")
                if a.ndim == 1:
                    a = a[None, :]
                if a.ndim != 2:
                    raise ValueError(f"{name}[{i}]: expected (n_channels, n_timepoints), got shape {a.shape}")
                out.append(np.ascontiguousarray(a, dtype=np.float32))
            if len({a.shape[0] for a in out}) > 1:
                raise ValueError(f"{name}: cases have different channel counts {sorted({a.shape[0] for a in out})}")
            if len({a.shape for a in out}) == 1:
                return np.ascontiguousarray(np.stack(out))
            return out
    X = check_array(X, dtype=np.float32, allow_nd=True, ensure_min_features=1, input_name=name)
    if X.ndim == 2:
        X = X[:, None, :]
    if X.ndim != 3:
        raise ValueError(f"{name}: expected (n_cases, n_channels, n_timepoints), got shape {X.shape}")
    return np.ascontiguousarray(X, dtype=np.float32)


def n_channels(X):
    return X.shape[1] if isinstance(X, np.ndarray) else X[0].shape[0]


def n_cases(X):
    return X.shape[0] if isinstance(X, np.ndarray) else len(X)
