"""The CLI's experiments from Python: each writes the folder the CLI writes and returns its
`report.json` as a dict (the same report, field for field)."""
import json
import os

from . import _native


def _run(command, verbose=True, **options):
    """Progress lines (one per epoch, fold, method) go to stderr unless `verbose=False`."""
    opts = {k: (os.fspath(v) if isinstance(v, os.PathLike) else v) for k, v in options.items() if v is not None}
    return json.loads(_native.experiment(command, json.dumps(opts), bool(verbose)))


def train(data, model, out, *, holdout=0.2, seed=42, **options):
    """`touchstone train`: trains on the data's train side, tests on its test split (or a hold-out)."""
    return _run("train", data=data, model=model, out=out, holdout=holdout, seed=seed, **options)


def cv(data, model, out, *, folds=5, seed=42, jobs=1, fold=None, merge=False, **options):
    """`touchstone cv`: grouped, stratified K-fold cross-validation (`out/fold-K/` and the aggregate).

    `jobs`: folds trained at once (the same folds as one at a time). `fold=K`: train only fold K
    (one task of a cluster job) and return its report; `merge=True`: train nothing, aggregate
    the finished folds (given the options they ran with). See docs/scale-out.md."""
    return _run("cv", data=data, model=model, out=out, folds=folds, seed=seed, jobs=jobs, fold=fold, merge=merge, **options)


def compare(data, methods, out, *, folds=None, seed=42, raw=False, epochs=None, verbose=True):
    """`touchstone compare`: several methods on identical splits (accuracy, Acc_min, params, latency)."""
    if isinstance(methods, str):
        methods = [m.strip() for m in methods.split(",") if m.strip()]
    return _run("compare", verbose, data=data, methods=list(methods), out=out, folds=folds, seed=seed, raw=raw, epochs=epochs)


def robustness(model, data, out, **options):
    """`touchstone robustness`: degrades the model's held-out data per modality subset."""
    return _run("robustness", model=model, data=data, out=out, **options)


def evaluate(model, data, out, *, split="test", latency_calls=1000, length_mismatch="error"):
    """`touchstone eval`: scores a model folder on a split of the data."""
    return _run("eval", model=model, data=data, out=out, split=split, latency_calls=latency_calls, length_mismatch=length_mismatch)


def methods():
    """The registered methods: `[(name, kind, learns classes, learns values, description)]`."""
    return [tuple(m) for m in _native.methods()]
