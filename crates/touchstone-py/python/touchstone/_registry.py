"""Which estimator class serves each registered method, derived from the Rust method registry
(`_native.methods()`, the table `touchstone compare --methods` and `--model` read): adding a
method there adds its estimator here. No scikit-learn import, so `import touchstone` stays light.
"""
from . import _native

# Registry names whose estimator covers a family through a parameter (`size`, `variant`,
# `fusion`, `architecture`): the prefix or name -> the class stem.
_FAMILIES = (("haptr2-", "Haptr"), ("haptr-", "Haptr"), ("tcn-", "Tcn"), ("fusion-", "Fusion"))
_STIFFNESS = ("cnn", "cnn-lstm", "cnn-bilstm")
# Words spelled otherwise than capitalised in class names.
_WORDS = {"minirocket": "MiniRocket", "1nn": "OneNn"}


def class_stem(name):
    """`rocket-per-channel` -> `RocketPerChannel`; a family member -> the family's stem."""
    for prefix, stem in _FAMILIES:
        if name.startswith(prefix):
            return stem
    if name in _STIFFNESS:
        return "Stiffness"
    return "".join(_WORDS.get(w, w.capitalize()) for w in name.split("-"))


def registered():
    """`[(class name, method name, kind, help, learns classes)]`, one row per registered method
    and target kind it learns (a method that learns both has a classifier and a regressor)."""
    rows = []
    for name, kind, classes, values, help_ in _native.methods():
        stem = class_stem(name)
        if classes:
            rows.append((stem + "Classifier", name, kind, help_, True))
        if values:
            rows.append((stem + "Regressor", name, kind, help_, False))
    return rows


def class_names():
    """Every estimator class of a registered method, in registry order, each once."""
    seen = []
    for cls, *_ in registered():
        if cls not in seen:
            seen.append(cls)
    return seen
