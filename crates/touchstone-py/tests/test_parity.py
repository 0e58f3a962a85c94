"""The Python package and the CLI are one implementation: the same data and seed give the same
report and byte-identical model files, and a model folder from either serves the other."""
import json
import pathlib

import numpy as np

import touchstone as ts

# What a run measures rather than computes: left out of the comparisons.
TIMINGS = {"train_samples_per_s", "train_s", "latency_us", "latency_median_us", "latency_p99_us", "seconds", "weights_sha256", "wall_s"}


def _strip(v):
    if isinstance(v, dict):
        return {k: _strip(x) for k, x in v.items() if k not in TIMINGS and "latency" not in k and not k.endswith("_s")}
    if isinstance(v, list):
        return [_strip(x) for x in v]
    return v


def _json(p):
    return json.loads(pathlib.Path(p).read_text())


def test_train_from_python_writes_the_report_and_model_the_cli_writes(shared, cli, tmp_path):
    data = f"ts:{shared}/BasicMotions?modalities=acc:0-2,gyro:3-5"
    a, b = tmp_path / "py", tmp_path / "cli"
    r = ts.train(data, "haptr2-light", a, epochs=4, seed=7, latency_calls=5, verbose=False)
    cli("train", "--data", data, "--model", "haptr2-light", "--epochs", "4", "--seed", "7", "--out", b, "--latency-calls", "5")
    assert _strip(r) == _strip(_json(b / "report.json"))
    assert r["accuracy"] == _json(b / "report.json")["accuracy"]
    assert (a / "model.bpk").read_bytes() == (b / "model.bpk").read_bytes()
    assert _strip(_json(a / "model.json")) == _strip(_json(b / "model.json"))


def test_an_estimator_fitted_on_arrays_is_byte_for_byte_the_model_the_cli_trains(shared, cli, tmp_path):
    ds = ts.load(f"ts:{shared}/BasicMotions")
    classes = sorted(ds.class_names)
    idx = np.array([classes.index(c) for c in ds.y], dtype=np.int64)
    # The same arrays as an npz dataset for the CLI: x is [N, T, C], the split marks the train side.
    d = tmp_path / "npz"
    d.mkdir()
    np.savez(d / "data.npz", x=ds.X.transpose(0, 2, 1), y=idx, split=ds.split.astype(np.int64))
    (d / "data.toml").write_text(
        f"channels = {json.dumps(ds.channel_names)}\nclasses = {json.dumps(classes)}\n"
        '[[modalities]]\nname = "acc"\nchannels = [0, 1, 2]\n[[modalities]]\nname = "gyro"\nchannels = [3, 4, 5]\n'
    )
    cli("train", "--data", f"npz:{d}", "--model", "haptr2-light", "--epochs", "4", "--seed", "3", "--out", tmp_path / "cli", "--latency-calls", "5")
    X_train, y_train, X_test, y_test = ds.train_test()
    clf = ts.HaptrClassifier(modalities={"acc": [0, 1, 2], "gyro": [3, 4, 5]}, epochs=4, random_state=3, channel_names=ds.channel_names)
    clf.fit(X_train, y_train).save(tmp_path / "py")
    assert (tmp_path / "py" / "model.bpk").read_bytes() == (tmp_path / "cli" / "model.bpk").read_bytes()
    py, cl = _strip(_json(tmp_path / "py" / "model.json")), _strip(_json(tmp_path / "cli" / "model.json"))
    assert py.pop("data_spec") == "python:arrays" and cl.pop("data_spec") == f"npz:{d}"
    assert py == cl
    # The CLI's test accuracy is the estimator's score on the same test cases.
    assert abs(clf.score(X_test, y_test) - _json(tmp_path / "cli" / "report.json")["accuracy"]) < 1e-9


def test_a_cli_model_predicts_in_python_what_the_cli_predicts(shared, cli, tmp_path):
    data = f"ts:{shared}/BasicMotions"
    cli("train", "--data", data, "--model", "tcn-light", "--epochs", "3", "--seed", "1", "--out", tmp_path / "m", "--latency-calls", "5")
    ds = ts.load(data)
    x = ds.X[ds.split == 1][:1]
    sample = tmp_path / "s.csv"
    np.savetxt(sample, x[0].T, delimiter=",", header=",".join(ds.channel_names), comments="")
    out = json.loads(cli("predict", "--model", tmp_path / "m", "--input", sample).strip().splitlines()[-1])
    m = ts.load_model(tmp_path / "m")
    p = m.predict_proba(x)[0]
    assert np.allclose(p, out["probabilities"], atol=1e-6)
    assert m.predict(x)[0] == out["class"]


def test_cross_validation_from_python_is_the_cli_cross_validation(shared, cli, tmp_path):
    data = f"ts:{shared}/BasicMotions"
    r = ts.cv(data, "tcn-light", tmp_path / "py", folds=3, epochs=2, seed=5, latency_calls=3, verbose=False)
    cli("cv", "--data", data, "--model", "tcn-light", "--folds", "3", "--epochs", "2", "--seed", "5", "--out", tmp_path / "cli", "--latency-calls", "3")
    assert _strip(r) == _strip(_json(tmp_path / "cli" / "report.json"))
    assert len(r["folds"]) == 3 and 0 <= r["mean_accuracy"] <= 1
    # One fold per call (as cluster tasks would), then a merge: the same report.
    kw = dict(folds=3, epochs=2, seed=5, latency_calls=3, verbose=False)
    for k in (1, 2, 3):
        f = ts.cv(data, "tcn-light", tmp_path / "split", fold=k, **kw)
        assert _strip(f) == _strip(r["folds"][k - 1])
    assert _strip(ts.cv(data, "tcn-light", tmp_path / "split", merge=True, **kw)) == _strip(r)
    # Two folds at once (each in an interpreter of its own): the same report again.
    assert _strip(ts.cv(data, "tcn-light", tmp_path / "jobs", jobs=2, **kw)) == _strip(r)


def test_compare_returns_the_cli_report(shared, tmp_path):
    r = ts.compare(f"ts:{shared}/BasicMotions", ["minirocket", "knn-dtw"], tmp_path / "c", verbose=False)
    assert r == _json(tmp_path / "c" / "report.json")
    assert [m["name"] for m in r["methods"]] == ["minirocket", "knn-dtw"]


def test_robustness_from_python_is_the_cli_report(shared, tmp_path):
    data = f"ts:{shared}/BasicMotions?modalities=acc:0-2,gyro:3-5"
    trained = ts.train(data, "haptr2-light", tmp_path / "m", epochs=3, seed=2, latency_calls=3, verbose=False)
    r = ts.robustness(tmp_path / "m", data, tmp_path / "r", scenarios="N,0", sweeps=["gaussian:0:0.5:3"], verbose=False)
    assert r == _json(tmp_path / "r" / "report.json")
    assert abs(r["clean_accuracy"] - trained["accuracy"]) < 1e-9
    assert len(r["sweeps"]) > 0 and len(r["scenarios"]) > 0
