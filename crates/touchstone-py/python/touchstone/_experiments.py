"""The CLI's experiments from Python: each writes the folder the CLI writes and returns its
`report.json` as a dict (the same report, field for field).

The functions are generated from the Rust experiment table (`_native.experiments()`): every
option of `touchstone_eval`'s `XOptions` is a parameter, with `XOptions::default()` as its
default, so a default is never spelled a second time here. The required options come first,
positionally (and `out`, where it has a default); the rest are keyword-only.
"""
import json
import os

from . import _native

# Python names of experiments whose CLI name is not an identifier or reads otherwise here.
_PYTHON_NAMES = {"eval": "evaluate"}
# List options the CLI takes comma-separated (`--methods a,b`, `--n 0,50`): a string given for
# one is split the same way. Other lists (robustness `sweeps`, whose items hold commas) take a
# string as their one item.
_COMMA_LISTS = ("methods", "n")

_ABOUT = {
    "train": "`touchstone train`: trains on the data's train side, tests on its test split (or a hold-out).",
    "eval": "`touchstone eval`: scores a model folder on a split of the data.",
    "cv": """`touchstone cv`: grouped, stratified K-fold cross-validation (`out/fold-K/` and the aggregate).

    `jobs`: folds trained at once (the same folds as one at a time). `fold=K`: train only fold K
    (one task of a cluster job) and return its report; `merge=True`: train nothing, aggregate
    the finished folds (given the options they ran with). `executor=EX`: any
    `concurrent.futures.Executor` (a `ProcessPoolExecutor`, dask.distributed's
    `Client.get_executor()`, Ray's) runs one fold per task, then the folds are merged here: the
    same report as one sequential run (`out` must be a folder every worker sees). See
    docs/scale-out.md.""",
    "sweep": """`touchstone sweep`: cross-validates every point of `grid` (`"seed=1,2;window=1.5,1.7"`), each in `out/POINT/`, and ranks them.

    Resumable (a finished point or fold is not rerun); `list_tasks=True` returns the
    `touchstone cv ... --fold K` command line of every unfinished (point, fold) for a scheduler,
    `merge=True` merges finished folds into the ranked report.""",
    "ablation": "`touchstone ablation`: the model trained on each modality alone and on all of them.",
    "sim2real": "`touchstone sim2real`: trained on simulated data plus N real samples, tested on the rest of the real set.",
    "compare": "`touchstone compare`: several methods on identical splits (accuracy, Acc_min, params, latency).",
    "adapt": "`touchstone adapt`: continues a model folder on new labelled data (new classes grow its head), replaying its exemplar memory; writes the adapted folder and a before/after report.",
    "robustness": "`touchstone robustness`: degrades the model's held-out data per modality subset.",
    "cluster": "`touchstone cluster`: groups the samples without labels by each method and scores the groups against the labels.",
    "silhouette": "`touchstone silhouette`: one clustering method's silhouette for each number of clusters.",
    "simulate-gripper": "`touchstone simulate gripper`: MuJoCo soft-gripper squeezes written as `npz:out`.",
    "simulate-terrain": "`touchstone simulate terrain`: MuJoCo foot steps on 8 terrains written as `npz:out`.",
    "demo": "`touchstone demo`: simulate terrain, train HAPTR2-Light, test, sweep noise, report.",
}


def _run(command, verbose=True, /, executor=None, **options):
    """Progress lines (one per epoch, fold, method) go to stderr unless `verbose=False`."""
    opts = {k: (os.fspath(v) if isinstance(v, os.PathLike) else v) for k, v in options.items() if v is not None}
    if executor is not None:
        return _cv_on(executor, verbose, opts)
    return json.loads(_native.experiment(command, json.dumps(opts), bool(verbose)))


def _cv_fold(options, fold):
    """One fold of a cv (`touchstone cv ... --fold K`): an executor's task, importable by name
    wherever the executor runs it."""
    return _run("cv", False, **{**options, "fold": fold})


def _cv_on(executor, verbose, options):
    """`cv(..., executor=EX)`: every fold submitted as one task, then the merge, here."""
    if options.get("fold") is not None or options.get("merge"):
        raise ValueError("cv: executor= runs every fold and merges them; give fold= or merge= without it")
    if options.get("jobs", 1) != 1:
        raise ValueError("cv: executor= and jobs= both say how the folds run; give one of them")
    folds = options.get("folds", DEFAULTS["cv"]["folds"])
    futures = [executor.submit(_cv_fold, options, k) for k in range(1, folds + 1)]
    # Every fold ends (a failed one raises here, the others still finish their folders).
    errors = []
    for k, f in enumerate(futures, start=1):
        try:
            f.result()
        except Exception as e:  # noqa: BLE001 (reported with its fold below)
            errors.append((k, e))
    if errors:
        k, e = errors[0]
        raise RuntimeError(f"cv: fold {k}/{folds} failed: {e}") from e
    return _run("cv", verbose, **{**options, "merge": True})


def _as_option(name, value, default):
    """A Python value as the Rust option wants it: a string for a list option split as the CLI
    splits it (numbers where the default holds numbers), a tuple as a list."""
    if isinstance(default, list) and isinstance(value, str):
        if name not in _COMMA_LISTS:
            return [value]
        parts = [p.strip() for p in value.split(",") if p.strip()]
        return [int(p) for p in parts] if default and all(isinstance(d, int) for d in default) else parts
    if isinstance(value, tuple):
        return list(value)
    return value


def _signature_default(value):
    """A default as it sits in a signature: lists as tuples (a signature's default is shared)."""
    return tuple(value) if isinstance(value, list) else value


def _experiment(name, required, defaults):
    """The Python function of the experiment `name`."""
    positional = list(required) + (["out"] if "out" in defaults and "out" not in required else [])
    keyword = [k for k in defaults if k not in positional]
    ns = {"_run": _run, "_as_option": _as_option, "_defaults": defaults, "_d": {k: _signature_default(v) for k, v in defaults.items()}}
    # `cv` also takes `executor=` (one fold per task), which is Python's alone.
    extra = ["executor=None"] if name == "cv" else []
    params = [p if p in required else f"{p}=_d[{p!r}]" for p in positional] + ["*"] + [f"{k}=_d[{k!r}]" for k in keyword] + extra + ["verbose=True", "**unknown"]
    names = positional + keyword
    # A misspelt option reaches Rust, which refuses it by name with the list of the known ones
    # (`unknown option `bogus`: expected one of ...`), as the CLI does.
    body = "    return _run({name!r}, verbose, {extra}**unknown, **{{k: _as_option(k, v, _defaults[k]) for k, v in (({items}))}})\n".format(
        name=name, extra="executor=executor, " if extra else "", items=", ".join(f"({k!r}, {k})" for k in names) + ","
    )
    py_name = _PYTHON_NAMES.get(name, name.replace("-", "_"))
    exec(f"def {py_name}({', '.join(params)}):\n{body}", ns)  # noqa: S102 (one call, generated from the Rust table)
    fn = ns[py_name]
    fn.__module__ = __name__
    fn.__doc__ = _ABOUT.get(name, f"`touchstone {name}`.") + "\n\n    Parameters are the CLI's flags (with `-` as `_`), defaults the CLI's; `verbose=False` silences progress."
    fn.rust_name = name
    return py_name, fn


EXPERIMENTS = {}
# Each experiment's Rust defaults (`XOptions::default()`), by its Rust name.
DEFAULTS = {}
for _name, _required, _defaults in _native.experiments():
    DEFAULTS[_name] = json.loads(_defaults)
    _py, _fn = _experiment(_name, _required, DEFAULTS[_name])
    globals()[_py] = _fn
    EXPERIMENTS[_py] = _fn


def methods():
    """The registered methods: `[(name, kind, learns classes, learns values, description)]`."""
    return [tuple(m) for m in _native.methods()]
