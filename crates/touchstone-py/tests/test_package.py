"""The package as a user meets it: loading data specs, unequal lengths, streaming rows, pickles,
and one-line errors for bad input."""
import json
import pickle

import numpy as np
import pytest

import touchstone as ts


def test_load_gives_aeon_arrays_and_the_metadata(shared):
    ds = ts.load(f"ts:{shared}/BasicMotions?modalities=acc:0-2,gyro:3-5")
    assert ds.X.shape == (80, 6, 100) and ds.X.dtype == np.float32
    assert list(ds.split) == [0] * 40 + [1] * 40
    assert sorted(set(ds.y)) == ["Badminton", "Running", "Standing", "Walking"]
    assert ds.modalities == [("acc", [0, 1, 2]), ("gyro", [3, 4, 5])]
    assert ds.task == "classification" and ds.groups is None
    # Unequal lengths come as a list of (C, T_i) arrays (aeon's layout).
    jv = ts.load(f"ts:{shared}/JapaneseVowels")
    assert isinstance(jv.X, list) and jv.X[0].shape[0] == 12 and len({x.shape[1] for x in jv.X}) > 1
    # A ROS 2 bag folder: runs are groups.
    bags = ts.load(f"rosbag:{shared}/vulpi_bags")
    assert bags.X.ndim == 3 and bags.groups is not None and len(set(bags.groups)) > 10


def test_a_bad_spec_is_a_value_error_naming_the_file(tmp_path):
    with pytest.raises(ValueError, match="nope"):
        ts.load(f"ts:{tmp_path}/nope.ts")
    with pytest.raises(ValueError, match="model"):
        ts.load_model(tmp_path)


def test_unequal_lengths_train_and_predict(shared):
    jv = ts.load(f"ts:{shared}/JapaneseVowels")
    X_train, y_train, X_test, y_test = jv.train_test()
    knn = ts.KnnDtwClassifier().fit(X_train, y_train)
    # Published 1-NN DTW (full window) on JapaneseVowels: 0.95; k = 3 is close.
    assert knn.score(X_test, y_test) > 0.9
    tcn = ts.TcnClassifier(epochs=15, random_state=0).fit(X_train, y_train)
    assert tcn.score(X_test, y_test) > 0.8


def test_streaming_rows_equals_predicting_each_window_offline(shared):
    ds = ts.load(f"ts:{shared}/BasicMotions")
    X_train, y_train, X_test, _ = ds.train_test()
    clf = ts.HaptrClassifier(modalities="acc:0-2,gyro:3-5", epochs=5, random_state=2).fit(X_train, y_train)
    rows = np.concatenate([x.T for x in X_test[:4]])  # 400 rows, windows straddle cases
    stream, t, stride = clf.model_.stream(stride=7), clf.model_.seq_len, 7
    got = [(i, p) for i, row in enumerate(rows) if (p := stream.push(row)) is not None]
    assert [i for i, _ in got] == list(range(max(t, stride) - 1, len(rows), stride))
    windows = np.stack([rows[i + 1 - t : i + 1].T for i, _ in got])
    offline = clf.model_.predict_proba(windows)
    assert np.allclose(np.stack([p["probabilities"] for _, p in got]), offline, atol=1e-6)
    assert [p["class"] for _, p in got] == list(clf.model_.predict(windows))


def test_novelty_scores_and_the_streams_unknown_flag_follow_the_calibrated_threshold(shared, tmp_path):
    ds = ts.load(f"ts:{shared}/BasicMotions")
    X_train, y_train, X_test, _ = ds.train_test()
    clf = ts.HaptrClassifier(epochs=5, random_state=1).fit(X_train, y_train)
    scores = clf.novelty_score(X_test)
    assert scores.shape == (len(X_test),) and np.isfinite(scores).all()
    threshold = clf.model_.novelty_threshold
    assert threshold is not None and np.isfinite(threshold)
    stream, t = clf.model_.stream(stride=100), clf.model_.seq_len
    rows = np.concatenate([x.T for x in X_test[:5]])  # windows end where each case ends
    got = [p for row in rows if (p := stream.push(row)) is not None]
    assert len(got) == 5
    for k, p in enumerate(got):
        assert abs(p["novelty"] - scores[k]) < 1e-4
        assert p["unknown"] == (p["novelty"] > threshold)
        assert p["class"] in clf.classes_  # the most probable known class, as predict gives
        assert p["novelty_windows"] == 1  # separate cases: no runs to smooth over
    # BasicMotions' validation cases are separate recordings: no stream calibration, each window
    # alone, and none is rescored without its own recording.
    assert "stream" not in clf.model_.manifest()["novelty"]
    assert clf.model_.manifest()["novelty"]["held_out_recording_samples"] == 0
    # `false_alarm_rate` moves the threshold along the same scores (same seed, same weights).
    loose = ts.HaptrClassifier(epochs=5, random_state=1, false_alarm_rate=0.5).fit(X_train, y_train)
    assert loose.model_.manifest()["novelty"]["false_alarm_rate"] == 0.5
    assert loose.model_.novelty_threshold <= threshold
    assert np.array_equal(loose.novelty_score(X_test), scores)
    with pytest.raises(ValueError, match="--false-alarm-rate 1.5: expected a share of known windows in"):
        ts.HaptrClassifier(epochs=1, false_alarm_rate=1.5).fit(X_train, y_train)
    assert clf.model_.stream(stride=100).novelty_window == 1
    with pytest.raises(ValueError, match="novelty_window: .*no stream calibration"):
        clf.model_.stream(stride=100, novelty_window=10)
    with pytest.raises(ValueError, match="predicts a real value, not a class"):
        ts.StiffnessRegressor(architecture="cnn", epochs=1, random_state=0).fit(X_train, np.arange(len(X_train), dtype=float)).model_.novelty_score(X_test)
    # A classical method has no novelty score (nor a threshold).
    ts.MiniRocketClassifier(random_state=0).fit(X_train, y_train).save(tmp_path / "mini")
    mini = ts.load_model(tmp_path / "mini")
    assert mini.novelty_threshold is None
    with pytest.raises(ValueError, match="novelty scores are a single-label deep classifier's"):
        mini.novelty_score(X_test)


def test_partial_fit_learns_a_new_class_keeps_the_old_ones_and_pickles_its_memory(shared, tmp_path):
    ds = ts.load(f"ts:{shared}/BasicMotions")
    X_train, y_train, X_test, y_test = ds.train_test()
    known, new = y_train != "Badminton", y_train == "Badminton"
    clf = ts.HaptrClassifier(variant="haptr", random_state=3)
    # The first call fits (with `classes`, the ones it knows); later calls adapt.
    clf.partial_fit(X_train[known], y_train[known], classes=np.unique(y_train[known]))
    before = clf.predict(X_test[y_test != "Badminton"])
    manifest = clf.model_.manifest()
    assert sum(manifest["exemplars"]["class_windows"]) == manifest["exemplars"]["windows"] > 0
    old_classes = list(clf.classes_)
    again = pickle.loads(pickle.dumps(clf))  # the memory travels with the model
    short = pickle.loads(pickle.dumps(clf))
    clf.partial_fit(X_train[new], y_train[new])
    assert list(clf.classes_) == old_classes + ["Badminton"], "the new class is appended, the old outputs keep their place"
    assert clf.predict_proba(X_test).shape == (len(X_test), 4)
    new_acc = np.mean(clf.predict(X_test[y_test == "Badminton"]) == "Badminton")
    old_before = np.mean(before == y_test[y_test != "Badminton"])
    old_after = np.mean(clf.predict(X_test[y_test != "Badminton"]) == y_test[y_test != "Badminton"])
    assert new_acc >= 0.8, new_acc
    assert old_after >= old_before - 0.1, (old_before, old_after)
    record = clf.model_.manifest()["adaptations"][0]
    assert record["classes_added"] == ["Badminton"] and record["adapt_windows"] + record["validation_windows"] == int(new.sum())
    # Deterministic: the unpickled base adapted with the same seed gives the same model.
    again.partial_fit(X_train[new], y_train[new])
    assert np.array_equal(again.predict_proba(X_test), clf.predict_proba(X_test))
    # The `adapt_*` parameters set the adaptation as `touchstone adapt`'s flags do.
    short.set_params(adapt_epochs=2, adapt_distill=0.0, adapt_learning_rate=1e-3).partial_fit(X_train[new], y_train[new])
    quick = short.model_.manifest()["adaptations"][0]
    assert (quick["epochs"], quick["distill"], quick["lr"]) == (2, 0.0, 1e-3), quick
    assert (record["distill"], record["epochs"]) == (1.0, record["epochs"]) and record["epochs"] > 2, record
    # The adapted folder is a model like any other.
    clf.save(tmp_path / "adapted")
    assert ts.load_model(tmp_path / "adapted").class_names == old_classes + ["Badminton"]
    with pytest.raises(ValueError, match="not in classes"):
        ts.HaptrClassifier(epochs=1).partial_fit(X_train, y_train, classes=["Standing"])


def test_a_spectrogram_front_end_takes_raw_cases_and_rows(shared):
    # The front-end is part of the model: fit, predict and Stream all take raw time steps.
    ds = ts.load(f"ts:{shared}/BasicMotions")
    X_train, y_train, X_test, y_test = ds.train_test()
    clf = ts.HaptrClassifier(modalities="acc:0-2,gyro:3-5", features="spectrogram:window=20,hop=10", epochs=60, random_state=0)
    clf.fit(X_train, y_train)
    assert clf.model_.seq_len == 100, "the raw window, not the 9 frames the network reads"
    assert clf.score(X_test, y_test) >= 0.8  # 0.875 measured (raw inputs: 1.0)
    rows = np.concatenate([x.T for x in X_test[:4]])
    stream, t = clf.model_.stream(stride=9), clf.model_.seq_len
    got = [(i, p) for i, row in enumerate(rows) if (p := stream.push(row)) is not None]
    windows = np.stack([rows[i + 1 - t : i + 1].T for i, _ in got])
    assert np.allclose(np.stack([p["probabilities"] for _, p in got]), clf.model_.predict_proba(windows), atol=1e-6)
    with pytest.raises(ValueError, match="window=1"):
        ts.HaptrClassifier(features="spectrogram:window=1", epochs=1).fit(X_train, y_train)


def test_pickles_round_trip_the_exact_model(shared):
    ds = ts.load(f"ts:{shared}/BasicMotions")
    X_train, y_train, X_test, y_test = ds.train_test()
    for est in [ts.HaptrClassifier(epochs=3, random_state=1), ts.MiniRocketClassifier(random_state=1)]:
        est.fit(X_train, y_train)
        back = pickle.loads(pickle.dumps(est))
        assert np.array_equal(back.predict(X_test), est.predict(X_test))
        assert np.array_equal(back.predict_proba(X_test), est.predict_proba(X_test))


def test_classical_estimators_pickle_their_fitted_state_and_save_the_cli_folder(shared, cli, tmp_path, monkeypatch):
    ds = ts.load(f"ts:{shared}/BasicMotions")
    X_train, y_train, X_test, _ = ds.train_test()
    test_spec = f"ts:{shared}/BasicMotions/BasicMotions_TEST.ts"
    fitted = [cls(random_state=3).fit(X_train, y_train) for cls in (ts.RocketClassifier, ts.MiniRocketClassifier, ts.KnnDtwClassifier)]
    covid = ts.load(f"ts:{shared}/Covid3Month")
    cx, cy, cx_test, _ = covid.train_test()
    regressor = ts.MiniRocketRegressor(random_state=3).fit(cx, cy)
    blobs = [pickle.dumps(est) for est in [*fitted, regressor]]

    def no_fit(*args, **kwargs):
        raise AssertionError("unpickling fitted a model")

    monkeypatch.setattr(ts._native, "fit_classical", no_fit)
    for est, blob in zip(fitted, blobs):
        back = pickle.loads(blob)
        assert "_fit_args" not in back.__dict__, "the pickle holds the fitted state, not the training arrays"
        assert np.array_equal(back.predict(X_test), est.predict(X_test))
        assert np.array_equal(back.predict_proba(X_test), est.predict_proba(X_test))
        # The folder it saves is the one `touchstone predict` and `load_model` serve.
        folder = tmp_path / est.fitted_.__class__.__name__ / type(est).__name__
        est.save(folder)
        served = ts.load_model(folder)
        assert np.array_equal(np.asarray(served.predict_proba(X_test), dtype=np.float64), est.predict_proba(X_test))
    back = pickle.loads(blobs[-1])
    assert np.array_equal(back.predict(cx_test), regressor.predict(cx_test))
    monkeypatch.undo()
    # The CLI's `train` with the same seed fits the same model (its classes in the file's order,
    # the estimator's sorted): its folder predicts what the estimator does, column for column.
    cli("train", "--data", f"ts:{shared}/BasicMotions", "--model", "minirocket-softmax", "--seed", "3", "--latency-calls", "5", "--out", tmp_path / "cli")
    est = ts.MiniRocketSoftmaxClassifier(random_state=3).fit(X_train, y_train)
    order = [json.loads((tmp_path / "cli" / "model.json").read_text())["class_names"].index(c) for c in est.classes_]
    lines = [json.loads(line) for line in cli("predict", "--model", tmp_path / "cli", "--input", test_spec).splitlines()]
    from_cli = np.array([l["probabilities"] for l in lines], dtype=np.float32)[:, order]
    assert np.array_equal(np.array([l["class"] for l in lines]), est.predict(X_test))
    assert np.allclose(from_cli, est.predict_proba(X_test), atol=1e-6), "the softmax head's probabilities"


def test_bad_arrays_are_refused_with_a_clear_error(shared):
    ds = ts.load(f"ts:{shared}/BasicMotions")
    X_train, y_train, X_test, _ = ds.train_test()
    bad = X_train.copy()
    bad[3, 2, 5] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        ts.HaptrClassifier(epochs=1).fit(bad, y_train)
    clf = ts.RocketClassifier(random_state=0).fit(X_train, y_train)
    with pytest.raises(ValueError, match="X has 5 features, but RocketClassifier is expecting 6"):
        clf.predict(X_test[:, :5])
    with pytest.raises(ValueError, match="channel_names"):
        ts.TcnClassifier(epochs=1, channel_names=["a"]).fit(X_train, y_train)
    with pytest.raises(ValueError, match="unknown option"):
        ts.train("ts:x", "tcn-light", "/tmp/never", bogus=1)


def test_clusterers_group_well_separated_series():
    rng = np.random.default_rng(0)
    t = np.linspace(0, 1, 40)
    X = np.concatenate([np.sin(2 * np.pi * f * t) + 0.05 * rng.standard_normal((30, 1, 40)) for f in (1, 3, 7)])
    truth = np.repeat([0, 1, 2], 30)
    from sklearn.metrics import adjusted_rand_score

    for est in [ts.KMeansClustering(n_clusters=3, random_state=0), ts.WardClustering(n_clusters=3), ts.DecClustering(n_clusters=3, random_state=0)]:
        assert adjusted_rand_score(truth, est.fit_predict(X)) > 0.9, type(est).__name__


def test_the_readme_example_runs_as_written(shared, tmp_path, monkeypatch):
    """The README's Python example, run from the repository root as a user would."""
    import contextlib
    import io
    import pathlib
    import re

    repo = pathlib.Path(__file__).resolve().parents[3]
    readme = (repo / "README.md").read_text()
    code = re.search(r"## Python\n.*?```python\n(.*?)```", readme, re.S).group(1)
    code = code.replace("../shared/data", str(shared)).replace("runs/basicmotions-py", str(tmp_path / "m"))
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code, "README.md", "exec"), {})
    lines = out.getvalue().splitlines()
    assert float(lines[0]) >= 0.75, f"test accuracy {lines[0]}"
    assert len(lines) > 1 and lines[1].split()[0] in {"Badminton", "Running", "Standing", "Walking"}


def test_every_estimator_takes_random_state_and_imports_lazily():
    import subprocess
    import sys

    for name in ts._ESTIMATORS:
        est = getattr(ts, name)()
        assert "random_state" in est.get_params(), name
    # Loading a model and predicting needs numpy and the extension, not scikit-learn.
    code = "import sys, touchstone; touchstone.load_model; assert 'sklearn' not in sys.modules, 'sklearn imported'"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_every_registered_method_has_an_estimator_that_trains_it():
    """The estimators derive from the Rust registry: each registered method has a classifier
    when it learns classes and a regressor when it learns values, and an estimator made for one
    method (not a family with a parameter) asks Rust for exactly that method."""
    for name, kind, classes, values, _help in ts.methods():
        stem = ts._registry.class_stem(name)
        for cls, wanted in ((stem + "Classifier", classes), (stem + "Regressor", values)):
            if not wanted:
                continue
            assert hasattr(ts, cls), (name, cls)
            est = getattr(ts, cls)()
            assert cls in ts.__all__, cls
            assert type(est).__init__.__qualname__ == f"{cls}.__init__", "explicit constructor"
            assert est.__sklearn_tags__().input_tags.three_d_array, cls
            if kind == "deep":
                # Family estimators pick the name by a parameter; the others have one name.
                assert name in {est._model_name()} or stem in {"Haptr", "Tcn", "Fusion", "Stiffness"}, (name, cls)
            else:
                assert est._name() == name or stem in {"Rocket", "MiniRocket", "KnnDtw"}, (name, cls)
    for new in ["CnnSpectrogramClassifier", "RocketPerChannelClassifier", "RocketPerChannelRegressor", "MiniRocketSoftmaxClassifier",
                "OneNnDtwClassifier", "OneNnDtwRegressor", "KnnDtwBandClassifier", "KnnDtwBandRegressor"]:
        assert new in ts._ESTIMATORS, new


def test_estimators_built_from_the_registry_learn(shared):
    """Two of the estimators that exist only through the registry, on real data: 1-NN DTW and
    ROCKET per channel well above chance on BasicMotions (4 classes)."""
    ds = ts.load(f"ts:{shared}/BasicMotions")
    X_train, y_train, X_test, y_test = ds.train_test()
    assert ts.OneNnDtwClassifier().fit(X_train, y_train).score(X_test, y_test) >= 0.8
    assert ts.RocketPerChannelClassifier(random_state=0).fit(X_train, y_train).score(X_test, y_test) >= 0.8


def test_every_python_default_is_the_rust_default():
    """Field by field, for every experiment and every estimator: the Python default is the Rust
    options' `Default` (which the CLI's flags default to, tested on the Rust side)."""
    import inspect
    import json

    from touchstone import _estimators, _experiments, _native

    table = {name: (required, json.loads(defaults)) for name, required, defaults in _native.experiments()}
    assert {fn.rust_name for fn in _experiments.EXPERIMENTS.values()} == set(table), "one Python function per experiment"
    for py_name, fn in _experiments.EXPERIMENTS.items():
        required, defaults = table[fn.rust_name]
        assert getattr(ts, py_name) is fn and py_name in ts.__all__, py_name
        params = inspect.signature(fn).parameters
        # Python's own parameters: `verbose`, misspelt options (refused by Rust), and `cv`'s executor.
        assert set(params) - {"verbose", "unknown", "executor"} == set(defaults), (py_name, set(params) ^ set(defaults))
        for field, rust in defaults.items():
            python = params[field].default
            if field in required:
                assert python is inspect.Parameter.empty, (py_name, field)
            else:
                # Lists sit in signatures as tuples; JSON compares them as lists.
                assert json.loads(json.dumps(python)) == rust, (py_name, field, python, rust)

    train, compare, cluster = table["train"][1], table["compare"][1], table["cluster"][1]
    for name in ts._ESTIMATORS:
        est = getattr(ts, name)()
        params = est.get_params()
        assert params["random_state"] is None, name
        if isinstance(est, _estimators._Deep):
            for param, option in _estimators.TRAIN_OPTIONS.items():
                assert params[param] == train[option], (name, param, params[param], train[option])
            assert est._options()["seed"] == train["seed"], name
            if "class_weight" in params:
                assert (params["class_weight"] is None) == train["no_class_weights"], name
        elif isinstance(est, _estimators._Classical):
            assert params["raw"] == compare["raw"], name
            assert _estimators._seed(params["random_state"], _estimators.COMPARE_DEFAULTS["seed"]) == compare["seed"], name
        else:
            assert est._options()["seed"] == cluster["seed"], name


def test_experiments_take_lists_as_the_cli_does(tmp_path):
    """A string for a comma-separated list option is split as the CLI splits it; a required
    option left out is named."""
    from touchstone._experiments import _as_option

    assert _as_option("methods", "rocket, knn-dtw", []) == ["rocket", "knn-dtw"]
    assert _as_option("n", "0,20", [0, 50]) == [0, 20]
    assert _as_option("sweeps", "gaussian:0.1,0.2", ["uniform:0:0.25:11"]) == ["gaussian:0.1,0.2"]
    with pytest.raises(TypeError, match="real"):
        ts.sim2real("ts:x", "cnn", tmp_path / "o")
    with pytest.raises(ValueError, match="--out: expected an output folder"):
        ts.train("ts:x", "tcn-light", "")


def test_an_exported_onnx_graph_gives_predict_proba_in_onnx_runtime(shared, tmp_path):
    ort = pytest.importorskip("onnxruntime")
    ds = ts.load(f"ts:{shared}/BasicMotions")
    X_train, y_train, X_test, _ = ds.train_test()
    clf = ts.HaptrClassifier(modalities="acc:0-2,gyro:3-5", variant="haptr2", epochs=5, random_state=0).fit(X_train, y_train)
    summary = clf.model_.export_onnx(tmp_path / "m.onnx")
    assert summary["class_names"] == clf.model_.class_names
    assert summary["inputs"] == [["signal", ["batch", "100", "6"]]]
    session = ort.InferenceSession(str(tmp_path / "m.onnx"), providers=["CPUExecutionProvider"])
    rows = np.ascontiguousarray(X_test.transpose(0, 2, 1), dtype=np.float32)
    probabilities, weights = session.run(["probabilities", "modality_weights"], {"signal": rows})
    want = clf.model_.predict_proba(X_test)
    assert np.abs(probabilities - want).max() < 1e-4
    assert weights.shape == (len(X_test), 100, 2) and np.allclose(weights.sum(axis=2), 1.0, atol=1e-5)
    # The CLI's folder exports the same graph: the same bytes from the module function.
    clf.save(tmp_path / "folder")
    ts.export_onnx(tmp_path / "folder", tmp_path / "again.onnx")
    same = (tmp_path / "again.onnx").read_bytes() == (tmp_path / "m.onnx").read_bytes()
    assert same, "two exports of one model differ"
    with pytest.raises(ValueError, match="--batch `8`: expected 1 or dynamic"):
        ts.export_onnx(tmp_path / "folder", tmp_path / "x.onnx", batch=8)


def test_a_model_calibrated_with_its_memory_streams_the_novelty_predict_gives():
    # Enough validation cases (15 % of 240) to calibrate the memory's score on: the score is
    # the memory's local outlier factor, and a stream (whose ring holds standardised rows) must read the raw
    # window the memory distance is measured on, as predict does.
    rng = np.random.default_rng(0)
    n, t = 240, 64
    y = np.repeat(np.array(["slow", "fast"]), n // 2)
    steps = np.arange(t)
    X = np.stack(
        [np.stack([(1 + k) * np.sin(2 * np.pi * (steps + rng.integers(0, 20)) / (16.0 if c == "slow" else 5.0)) + 5 * k + 0.3 * rng.standard_normal(t) for k in range(3)]) for c in y]
    ).astype(np.float32)
    clf = ts.HaptrClassifier(epochs=3, random_state=0).fit(X, y)
    novelty = clf.model_.manifest()["novelty"]
    assert novelty["score"] == "memory-lof" and novelty["calibration_samples"] >= 20, novelty
    # Unlike anything it was trained on: a square wave of another period and offset.
    odd = np.sign(np.sin(2 * np.pi * steps / 9.0))[None, None, :].repeat(3, axis=1).astype(np.float32) * 4 - 2
    cases = np.concatenate([X[:4], odd])
    scores = clf.novelty_score(cases)
    stream = clf.model_.stream(stride=t)
    got = [p for row in np.concatenate([x.T for x in cases]) if (p := stream.push(row)) is not None]
    assert len(got) == len(cases)
    for k, p in enumerate(got):
        assert abs(p["novelty"] - scores[k]) < 1e-4 * max(1.0, abs(scores[k])), (k, p["novelty"], scores[k])
        assert p["unknown"] == (p["novelty"] > novelty["threshold"])
    assert scores[-1] > novelty["threshold"] and got[-1]["unknown"]
