"""Folds past one process: `ts.cv(..., executor=EX)` with any `concurrent.futures.Executor`
— a local process pool, and a real dask.distributed cluster on loopback (two worker processes)
— gives the folds and the report of one sequential `cv`; the estimators run under joblib's
dask backend for scikit-learn's searches."""
import json
import os
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor

import numpy as np
import pytest

import touchstone as ts
from conftest import without_timings


def _cv(data, out, **kw):
    return ts.cv(data, "haptr-light", str(out), folds=3, epochs=2, seed=7, latency_calls=5, verbose=False, **kw)


def same_folds(a, b):
    for k in (1, 2, 3):
        assert (a / f"fold-{k}" / "model.bpk").read_bytes() == (b / f"fold-{k}" / "model.bpk").read_bytes(), k
        assert json.loads((a / f"fold-{k}" / "fold.json").read_text()) == json.loads((b / f"fold-{k}" / "fold.json").read_text()), k


def dask_or_skip():
    try:
        import dask.distributed  # noqa: F401
    except ImportError:
        if os.environ.get("CI"):
            raise RuntimeError("dask[distributed] is missing: .ci/run installs it in .venv-ci")
        pytest.skip("dask[distributed] is not installed")


def test_cv_on_executors_equals_one_sequential_cv(shared, tmp_path):
    data = f"ts:{shared / 'BasicMotions'}"
    reference = without_timings(_cv(data, tmp_path / "seq"))
    assert len(reference["folds"]) == 3
    with ProcessPoolExecutor(2) as pool:
        assert without_timings(_cv(data, tmp_path / "pool", executor=pool)) == reference
    # Threads of one process take turns at training (one generator per process): same folds.
    with ThreadPoolExecutor(2) as pool:
        assert without_timings(_cv(data, tmp_path / "threads", executor=pool)) == reference
    for other in ("pool", "threads"):
        same_folds(tmp_path / "seq", tmp_path / other)
        assert without_timings(json.loads((tmp_path / other / "report.json").read_text())) == reference
    with ThreadPoolExecutor(1) as pool:
        with pytest.raises(ValueError, match="executor= and jobs="):
            _cv(data, tmp_path / "x", executor=pool, jobs=2)
        with pytest.raises(RuntimeError, match="fold 1/3 failed"):
            ts.cv("ts:/nonexistent", "haptr-light", str(tmp_path / "bad"), folds=3, verbose=False, executor=pool)


def test_cv_on_a_dask_cluster_and_grid_search_under_joblibs_dask_backend(shared, tmp_path):
    dask_or_skip()
    import joblib
    from dask.distributed import Client, LocalCluster
    from sklearn.model_selection import GridSearchCV

    data = f"ts:{shared / 'BasicMotions'}"
    reference = without_timings(_cv(data, tmp_path / "seq"))
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None) as cluster, Client(cluster) as client:
        assert len(client.scheduler_info()["workers"]) == 2
        report = _cv(data, tmp_path / "dask", executor=client.get_executor())
        assert without_timings(report) == reference
        same_folds(tmp_path / "seq", tmp_path / "dask")

        # scikit-learn's search with its fits on the cluster: the estimator pickles to the
        # workers and back, and scores what it scores in this process.
        X, y, _, _ = ts.load(data).train_test()
        grid = {"epochs": [2, 4]}
        est = ts.HaptrClassifier(random_state=0, modalities="acc:0-2,gyro:3-5")
        with joblib.parallel_backend("dask"):
            on_dask = GridSearchCV(est, grid, cv=2, n_jobs=2).fit(X, y)
        here = GridSearchCV(est, grid, cv=2, n_jobs=1).fit(X, y)
        np.testing.assert_allclose(on_dask.cv_results_["mean_test_score"], here.cv_results_["mean_test_score"])
        assert on_dask.best_params_ == here.best_params_
        np.testing.assert_array_equal(on_dask.predict(X), here.predict(X))


def test_sweep_from_python_ranks_its_points_and_lists_no_task_once_done(shared, tmp_path):
    data = f"ts:{shared / 'BasicMotions'}"
    kw = dict(grid="seed=1,2", folds=2, epochs=1, latency_calls=5, verbose=False)
    assert len(ts.sweep(data, "haptr-light", str(tmp_path / "s"), list_tasks=True, **kw)) == 4
    report = ts.sweep(data, "haptr-light", str(tmp_path / "s"), **kw)
    assert [p["params"] for p in report["points"]] == [{"seed": 1}, {"seed": 2}]
    assert sorted(p["rank"] for p in report["points"]) == [1, 2]
    assert report == json.loads((tmp_path / "s" / "report.json").read_text())
    assert ts.sweep(data, "haptr-light", str(tmp_path / "s"), list_tasks=True, **kw) == []
    with pytest.raises(ValueError, match="--fold-tasks"):
        ts.sweep(data, "haptr-light", str(tmp_path / "t"), fold_tasks=True, **kw)
