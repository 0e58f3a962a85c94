//! `touchstone._native`: the Rust side of the Python package. Each function turns numpy arrays
//! into the library's types, calls one library function (the same ones the CLI calls: nothing
//! here trains, predicts or scores by itself) with the GIL released, and turns the answer back
//! into numpy arrays or JSON text. The scikit-learn estimators around it are in
//! `python/touchstone/`.
//!
//! Series arrive as aeon lays them out, `(n_cases, n_channels, n_timepoints)` float32 (or a list
//! of `(n_channels, n_timepoints_i)` arrays for unequal lengths); the library's `Signal` is
//! time-major, so each case is transposed once on the way in.
// Every dependency is used (checked here for normal dependencies; dev-dependencies by the tests).
#![cfg_attr(not(test), deny(unused_crate_dependencies))]

// Declared only to unify features with the workspace's test build (see Cargo.toml).
use bitflags as _;
use fastrand as _;
use numpy::ndarray::{Array2, ArrayView2};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2, PyReadonlyArray3};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyList;
use serde::de::DeserializeOwned;
use serde::Serialize;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use touchstone_data::{Dataset, Modality, Partition, Sample, Signal, Target, TaskKind};
use touchstone_ros2 as _;
// `experiment` is the Python function below; the table of experiments is `table`.
use touchstone_eval::experiment as table;
use touchstone_eval::protocol::{self, TrainOptions};
use touchstone_models::infer::{Prediction, WindowClassifier};
use touchstone_models::{AnyModel, ClassicalModel};

/// Every error reaches Python as a `ValueError` with the library's one-line message.
fn value_error(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// Time-major signals from a `(n, C, T)` float32 array or a list of `(C, T_i)` arrays.
fn signals(x: &Bound<'_, PyAny>) -> PyResult<Vec<Signal>> {
    if let Ok(a) = x.extract::<PyReadonlyArray3<'_, f32>>() {
        let v = a.as_array();
        return Ok(v.outer_iter().map(|case| transposed(case)).collect());
    }
    if let Ok(list) = x.cast::<PyList>() {
        return list
            .iter()
            .enumerate()
            .map(|(i, item)| {
                let a = item
                    .extract::<PyReadonlyArray2<'_, f32>>()
                    .map_err(|_| value_error(format!("X[{i}]: expected a 2-D float32 array (n_channels, n_timepoints)")))?;
                Ok(transposed(a.as_array()))
            })
            .collect();
    }
    Err(value_error("X: expected a float32 array of shape (n_cases, n_channels, n_timepoints) or a list of (n_channels, n_timepoints) arrays"))
}

fn transposed(case: ArrayView2<'_, f32>) -> Signal {
    let (c, t) = case.dim();
    let mut data = Vec::with_capacity(c * t);
    for s in 0..t {
        data.extend(case.column(s).iter());
    }
    Signal::new(data, c.max(1))
}

/// A dataset of signals `x` and targets `y` (class indices into `class_names`, or real values
/// for `regression`), named as the Python caller names them.
fn dataset(
    x: &Bound<'_, PyAny>,
    y: &Bound<'_, PyAny>,
    classes: Vec<String>,
    channels: Option<Vec<String>>,
    modalities: Vec<(String, Vec<usize>)>,
) -> PyResult<Dataset> {
    let signals = signals(x)?;
    let regression = classes.is_empty();
    let targets: Vec<Target> = if regression {
        let y = y.extract::<PyReadonlyArray1<'_, f64>>()?;
        y.as_array().iter().map(|&v| Target::Real(v as f32)).collect()
    } else {
        let y = y.extract::<PyReadonlyArray1<'_, i64>>()?;
        y.as_array()
            .iter()
            .enumerate()
            .map(|(i, &k)| usize::try_from(k).map(Target::Class).map_err(|_| value_error(format!("y[{i}] = {k}: expected a class index ≥ 0"))))
            .collect::<PyResult<_>>()?
    };
    if targets.len() != signals.len() {
        return Err(value_error(format!("y has {} entries but X has {} cases", targets.len(), signals.len())));
    }
    let n_channels = signals.first().map(|s| s.channels).unwrap_or(0);
    let ds = Dataset {
        name: "the arrays".into(),
        samples: signals
            .into_iter()
            .zip(targets)
            .map(|(signal, target)| Sample { signal, target, group: None, partition: None, streams: Vec::new() })
            .collect(),
        channel_names: channels.unwrap_or_else(|| (0..n_channels).map(|i| format!("ch_{i}")).collect()),
        modalities: modalities.into_iter().map(|(name, channels)| Modality { name, channels }).collect(),
        class_names: classes,
        task: if regression { TaskKind::Regression } else { TaskKind::Classification },
        streams: Vec::new(),
        rate_hz: None,
    };
    ds.validate().map_err(value_error)?;
    Ok(ds)
}

/// `defaults` with the keys of the JSON object `overrides` replaced: the Rust defaults, and the
/// Python keyword arguments over them (an unknown key is an error naming it).
fn with_overrides<T: Serialize + DeserializeOwned>(defaults: &T, overrides: &str) -> PyResult<T> {
    let over: serde_json::Value = serde_json::from_str(overrides).map_err(value_error)?;
    table::with_overrides(defaults, &over).map_err(value_error)
}

/// A trained model folder, deep (predicted on the fast path) or classical.
#[pyclass(frozen, module = "touchstone._native")]
struct Model {
    inner: Arc<AnyModel>,
}

impl Model {
    /// One field of every case's prediction (`score`: the novelty or its energy) and the
    /// memory's score (NaN without the memory); refused for models without novelty scores.
    fn novelty_of(&self, py: Python<'_>, x: &Bound<'_, PyAny>, score: fn(&Prediction) -> Option<f32>) -> PyResult<(Vec<f32>, Vec<f32>)> {
        let signals = signals(x)?;
        let m = &self.inner;
        let preds = py.detach(|| m.predict(&signals)).map_err(value_error)?;
        let scores: Option<Vec<f32>> = preds.iter().map(score).collect();
        let scores = scores.ok_or_else(|| PyValueError::new_err(format!("{}: novelty scores are a single-label deep classifier's", m.name())))?;
        Ok((scores, preds.iter().map(|p| p.memory_distance.unwrap_or(f32::NAN)).collect()))
    }
}

#[pymethods]
impl Model {
    /// Loads a model folder (`model.json` + `model.bpk`, or a classical method's `model.json` +
    /// `model.safetensors`), as `touchstone predict` does.
    #[staticmethod]
    fn load(py: Python<'_>, dir: PathBuf) -> PyResult<Model> {
        let m = py.detach(|| AnyModel::load(&dir)).map_err(value_error)?;
        Ok(Model { inner: Arc::new(m) })
    }

    /// Writes the model folder (both files in one commit: a crash leaves the old model or the new).
    fn save(&self, py: Python<'_>, dir: PathBuf) -> PyResult<()> {
        let m = &self.inner;
        py.detach(|| touchstone_data::io::commit_folder(&dir, |stage| m.save(stage).map_err(anyhow::Error::from))).map_err(value_error)
    }

    /// Class probabilities `(n_cases, n_classes)`, columns in `class_names` order.
    fn predict_proba<'py>(&self, py: Python<'py>, x: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let signals = signals(x)?;
        let m = &self.inner;
        let k = m.class_names().len();
        let flat = py.detach(|| m.predict_proba(&signals)).map_err(value_error)?;
        Ok(Array2::from_shape_vec((flat.len() / k.max(1), k), flat).map_err(value_error)?.into_pyarray(py))
    }

    /// A regression model's predictions, in the target's units.
    fn predict_values<'py>(&self, py: Python<'py>, x: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let signals = signals(x)?;
        let m = &self.inner;
        Ok(py.detach(|| m.predict_values(&signals)).map_err(value_error)?.into_pyarray(py))
    }

    /// Novelty scores `(n_cases,)` (the local outlier factor among the exemplar memory's windows
    /// for a model calibrated with it, else the energy of the logits; above `novelty_threshold` the CLI calls a case
    /// `unknown`). A single-label deep classifier's only.
    fn novelty_score<'py>(&self, py: Python<'py>, x: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArray1<f32>>> {
        let (scores, _) = self.novelty_of(py, x, |p| p.novelty)?;
        Ok(scores.into_pyarray(py))
    }

    /// The novelty score's two candidates, `(energy, memory_distance)`, each `(n_cases,)`: the
    /// energy of the logits and the local outlier factor among the exemplar memory's windows
    /// (NaN for a model whose folder has no memory, or one calibrated before the factor). A single-label deep classifier's only.
    fn novelty_parts<'py>(&self, py: Python<'py>, x: &Bound<'py, PyAny>) -> PyResult<(Bound<'py, PyArray1<f32>>, Bound<'py, PyArray1<f32>>)> {
        let (energy, distance) = self.novelty_of(py, x, |p| p.energy)?;
        Ok((energy.into_pyarray(py), distance.into_pyarray(py)))
    }

    /// The novelty threshold calibrated at training (on the validation split, to a 5 %
    /// false-alarm rate); `None` for a model without one.
    #[getter]
    fn novelty_threshold(&self) -> Option<f32> {
        self.inner.deep().and_then(|m| m.manifest.novelty.as_ref()).map(|n| n.threshold)
    }

    /// HAPTR2's per-step modality weights `(n_timepoints, n_modalities)` for one case.
    fn modality_weights<'py>(&self, py: Python<'py>, x: &Bound<'py, PyAny>) -> PyResult<Option<Vec<Vec<f32>>>> {
        let signals = signals(x)?;
        let m = &self.inner;
        let mut preds = py.detach(|| m.predict(&signals[..1.min(signals.len())])).map_err(value_error)?;
        Ok(preds.pop().and_then(|p| p.modality_weights))
    }

    /// `model.json`, as text.
    fn manifest_json(&self) -> PyResult<String> {
        match &*self.inner {
            AnyModel::Deep(m) => serde_json::to_string(&m.manifest),
            AnyModel::Classical(m) => serde_json::to_string(&m.manifest),
        }
        .map_err(value_error)
    }

    #[getter]
    fn class_names(&self) -> Vec<String> {
        self.inner.class_names().to_vec()
    }

    #[getter]
    fn channel_names(&self) -> Vec<String> {
        self.inner.channel_names().to_vec()
    }

    #[getter]
    fn name(&self) -> String {
        self.inner.name().to_string()
    }

    #[getter]
    fn n_params(&self) -> usize {
        self.inner.params()
    }

    #[getter]
    fn seq_len(&self) -> usize {
        self.inner.seq_len()
    }

    #[getter]
    fn is_regression(&self) -> bool {
        self.inner.is_regression()
    }

    /// Median single-case latency (µs) of the fast path over `calls` calls, as the reports time it.
    fn latency_us(&self, py: Python<'_>, calls: usize) -> f64 {
        let m = &self.inner;
        py.detach(|| m.latency(calls.max(1), (calls / 10).max(1)).median)
    }

    /// Median latency (µs) of `predict_proba` on `x` timed inside Rust (the same call Python makes,
    /// without the binding): the baseline the Python per-call overhead is measured against.
    fn predict_proba_latency_us(&self, py: Python<'_>, x: &Bound<'_, PyAny>, calls: usize) -> PyResult<f64> {
        let signals = signals(x)?;
        let m = &self.inner;
        m.predict_proba(&signals).map_err(value_error)?;
        Ok(py.detach(|| {
            touchstone_data::timing::time_calls(calls.max(1), (calls / 10).max(1), || {
                std::hint::black_box(m.predict_proba(&signals).ok());
            })
            .median
        }))
    }

    /// A row-by-row classifier of the last `seq_len` rows, its novelty score smoothed over
    /// `novelty_window` training strides (default the model's choice).
    #[pyo3(signature = (stride, novelty_window=None))]
    fn stream(&self, stride: usize, novelty_window: Option<usize>) -> PyResult<Stream> {
        let window = WindowClassifier::with_novelty_window(self.inner.clone(), novelty_window, "novelty_window").map_err(value_error)?;
        Ok(Stream { state: Mutex::new(StreamState { window, since: 0 }), stride: stride.max(1) })
    }
}

struct StreamState {
    window: WindowClassifier<Arc<AnyModel>>,
    /// Rows pushed since the last classified window (or the start).
    since: usize,
}

/// Rows in, a prediction every `stride` rows once a whole window is held (the CLI's
/// `predict --stream`): for an `rclpy` subscription callback.
#[pyclass(frozen, module = "touchstone._native")]
struct Stream {
    state: Mutex<StreamState>,
    stride: usize,
}

#[pymethods]
impl Stream {
    /// Adds one raw row (the model's channels in order); returns `(class_index, probabilities,
    /// novelty, unknown, novelty_windows)` when a window is due, else `None`.
    #[allow(clippy::type_complexity)]
    fn push(&self, row: PyReadonlyArray1<'_, f32>) -> PyResult<Option<(usize, Vec<f32>, Option<f32>, bool, Option<usize>)>> {
        let row = row.as_slice().map_err(value_error)?;
        let mut s = self.state.lock().map_err(|_| PyRuntimeError::new_err("stream poisoned by an earlier panic"))?;
        let full = s.window.push(row).map_err(value_error)?;
        // As `predict --stream`: a window every `stride` rows, once the first is whole.
        s.since += 1;
        if !(full && s.since >= self.stride) {
            return Ok(None);
        }
        s.since = 0;
        let p = s.window.classify().map_err(value_error)?;
        let unknown = p.class == touchstone_models::infer::UNKNOWN;
        Ok(Some((p.class_index, p.probabilities, p.novelty, unknown, p.novelty_windows)))
    }

    #[getter]
    fn channel_names(&self) -> PyResult<Vec<String>> {
        Ok(self.state.lock().map_err(|_| PyRuntimeError::new_err("stream poisoned"))?.window.channels().to_vec())
    }

    /// Training strides the novelty score is smoothed over at most (1: each window alone).
    #[getter]
    fn novelty_window(&self) -> PyResult<usize> {
        Ok(self.state.lock().map_err(|_| PyRuntimeError::new_err("stream poisoned"))?.window.novelty_window())
    }
}

/// Runs `f` with the library's progress lines on when `verbose` (a library is quiet unless
/// asked: the module turns them off when it is imported).
fn with_notes<T>(verbose: bool, f: impl FnOnce() -> T) -> T {
    touchstone_data::set_notes(verbose);
    let out = f();
    touchstone_data::set_notes(false);
    out
}

/// A line chart PNG drawn by the CLI's own plotting (`touchstone_eval::plot`): `series` are
/// `(name, [(x, y), ...])`, `y_range` the axis limits (None: from the points).
#[pyfunction]
#[pyo3(signature = (path, title, x_label, y_label, series, y_range=None))]
fn line_chart(
    path: PathBuf,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: Vec<(String, Vec<(f64, f64)>)>,
    y_range: Option<(f64, f64)>,
) -> PyResult<()> {
    let series: Vec<touchstone_eval::plot::Series> =
        series.into_iter().map(|(name, points)| touchstone_eval::plot::Series { name, points }).collect();
    touchstone_eval::plot::line_chart_png(&path, title, x_label, y_label, &series, y_range).map_err(value_error)
}

/// Gives each case its group (recording, run, partition: the validation split keeps a group on
/// one side), one per case.
fn set_groups(ds: &mut Dataset, groups: Option<Vec<String>>) -> PyResult<()> {
    let Some(groups) = groups else { return Ok(()) };
    if groups.len() != ds.len() {
        return Err(value_error(format!("groups has {} entries but X has {} cases", groups.len(), ds.len())));
    }
    for (s, g) in ds.samples.iter_mut().zip(groups) {
        s.group = Some(g);
    }
    Ok(())
}

/// Trains a deep model on arrays: `options` (JSON) are `train`'s options over its defaults.
#[pyfunction]
#[pyo3(signature = (x, y, classes, channels, modalities, options, verbose=false, groups=None))]
#[allow(clippy::too_many_arguments)]
fn fit_deep(
    py: Python<'_>,
    x: &Bound<'_, PyAny>,
    y: &Bound<'_, PyAny>,
    classes: Vec<String>,
    channels: Option<Vec<String>>,
    modalities: Vec<(String, Vec<usize>)>,
    options: &str,
    verbose: bool,
    groups: Option<Vec<String>>,
) -> PyResult<Model> {
    let mut ds = dataset(x, y, classes, channels, modalities)?;
    set_groups(&mut ds, groups)?;
    let defaults = TrainOptions { data: "python:arrays".into(), model: "haptr2-light".into(), ..TrainOptions::default() };
    let a = with_overrides(&defaults, options)?;
    let m = py.detach(|| with_notes(verbose, || protocol::fit_dataset(&a, &ds))).map_err(value_error)?;
    Ok(Model { inner: Arc::new(AnyModel::from(m)) })
}

/// `model` continued on new labelled cases (`touchstone adapt`'s library call): `classes` are the
/// names `y` indexes (the model's classes and any new ones), `options` a JSON object of
/// `AdaptOptions` fields over their defaults.
#[pyfunction]
#[pyo3(signature = (model, x, y, classes, options, verbose=false, groups=None))]
#[allow(clippy::too_many_arguments)]
fn adapt_deep(
    py: Python<'_>,
    model: &Model,
    x: &Bound<'_, PyAny>,
    y: &Bound<'_, PyAny>,
    classes: Vec<String>,
    options: &str,
    verbose: bool,
    groups: Option<Vec<String>>,
) -> PyResult<Model> {
    let Some(base) = model.inner.deep() else {
        return Err(value_error(format!("{} is a classical method; partial_fit continues the training of deep classifiers", model.inner.name())));
    };
    let mut ds = dataset(x, y, classes, Some(base.manifest.channel_names.clone()), Vec::new())?;
    set_groups(&mut ds, groups)?;
    let defaults = touchstone_models::AdaptOptions { data_spec: "python:arrays".into(), ..Default::default() };
    let o = with_overrides(&defaults, options)?;
    let adapted = py.detach(|| with_notes(verbose, || touchstone_models::adapt(base, &ds, &o))).map_err(value_error)?;
    Ok(Model { inner: Arc::new(AnyModel::from(adapted.model)) })
}

/// A fitted classical method (ROCKET, MiniROCKET, KNN-DTW) of the method registry: the same
/// `ClassicalModel` a `train --model` folder holds, so a pickle carries its fitted state (the
/// manifest and the safetensors bytes), never the training arrays.
#[pyclass(frozen, module = "touchstone._native")]
struct Classical {
    model: ClassicalModel,
}

#[pymethods]
impl Classical {
    /// Class indices (classifiers) or values (regressors), one per case.
    fn predict<'py>(&self, py: Python<'py>, x: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let signals = signals(x)?;
        let m = &self.model;
        Ok(if m.is_regression() {
            py.detach(|| m.predict_values(&signals)).map_err(value_error)?.into_pyarray(py).into_any()
        } else {
            let k: Vec<i64> = py.detach(|| m.predict(&signals)).map_err(value_error)?.into_iter().map(|p| p.class_index as i64).collect();
            k.into_pyarray(py).into_any()
        })
    }

    /// Class probabilities `(n_cases, n_classes)` (one-hot rows for the ridge and KNN-DTW, the
    /// softmax head's probabilities).
    fn predict_proba<'py>(&self, py: Python<'py>, x: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let signals = signals(x)?;
        let m = &self.model;
        let k = m.manifest.class_names.len();
        let flat = py.detach(|| m.predict_proba(&signals)).map_err(value_error)?;
        Ok(Array2::from_shape_vec((flat.len() / k.max(1), k), flat).map_err(value_error)?.into_pyarray(py))
    }

    #[getter]
    fn n_params(&self) -> usize {
        self.model.manifest.params
    }

    /// `(model.json text, model.safetensors bytes)`: the fitted state, for a pickle or a folder.
    fn to_parts<'py>(&self, py: Python<'py>) -> PyResult<(String, Bound<'py, pyo3::types::PyBytes>)> {
        let (manifest, bytes) = self.model.to_parts();
        Ok((serde_json::to_string(&manifest).map_err(value_error)?, pyo3::types::PyBytes::new(py, &bytes)))
    }

    /// The model [`to_parts`] gave, checked whole as a folder is on load (no fitting).
    #[staticmethod]
    fn from_parts(manifest: &str, state: &[u8]) -> PyResult<Classical> {
        let m = touchstone_models::classical::ClassicalManifest::parse(manifest).map_err(|e| value_error(format!("model.json: {e}")))?;
        let model = ClassicalModel::from_parts(m, state, std::path::Path::new("model.json"), std::path::Path::new("model.safetensors"))
            .map_err(value_error)?;
        Ok(Classical { model })
    }

    /// Writes the model folder (`train --model` writes the same), in one commit.
    fn save(&self, py: Python<'_>, dir: PathBuf) -> PyResult<()> {
        let m = &self.model;
        py.detach(|| touchstone_data::io::commit_folder(&dir, |stage| m.save(stage).map_err(anyhow::Error::from))).map_err(value_error)
    }
}

/// Fits the registered classical method `name` (classes when `classes` is non-empty, else a real
/// target), on per-channel standardised inputs unless `raw`, as `compare` fits it.
#[pyfunction]
#[pyo3(signature = (name, x, y, classes, seed, raw))]
fn fit_classical(
    py: Python<'_>,
    name: &str,
    x: &Bound<'_, PyAny>,
    y: &Bound<'_, PyAny>,
    classes: Vec<String>,
    seed: u64,
    raw: bool,
) -> PyResult<Classical> {
    let method = touchstone_eval::methods::lookup(name).map_err(value_error)?;
    if method.kind != touchstone_eval::methods::Kind::Classical {
        return Err(value_error(format!("`{name}` is a deep model: use fit_deep")));
    }
    let regression = classes.is_empty();
    let ds = dataset(x, y, classes, None, Vec::new())?;
    if !regression {
        ds.require_classification().map_err(value_error)?;
    }
    let model = py.detach(|| ClassicalModel::fit_scaled(&ds, name, seed, "python:arrays", raw)).map_err(value_error)?;
    Ok(Classical { model })
}

/// Cluster labels of `x` by the `cluster` command's method `name`; `options` (JSON) over the
/// `cluster` defaults.
/// Exports the model folder `model_dir` as an ONNX graph at `out` (`batch`: "dynamic" or "1"):
/// the CLI's `touchstone export`. Returns what the graph reads and writes, as JSON text.
#[pyfunction]
#[pyo3(signature = (model_dir, out, batch="dynamic"))]
fn export_onnx(py: Python<'_>, model_dir: PathBuf, out: PathBuf, batch: &str) -> PyResult<String> {
    let batch = touchstone_export::Batch::parse(batch).map_err(value_error)?;
    let summary = py.detach(|| touchstone_export::export(&model_dir, touchstone_export::Format::Onnx, batch, &out)).map_err(value_error)?;
    serde_json::to_string(&summary).map_err(value_error)
}

#[pyfunction]
fn cluster<'py>(py: Python<'py>, name: &str, x: &Bound<'py, PyAny>, k: usize, options: &str) -> PyResult<Bound<'py, PyArray1<i64>>> {
    let signals = signals(x)?;
    let opts = with_overrides(&touchstone_eval::clustering::ClusterOptions::default(), options)?;
    let refs: Vec<&Signal> = signals.iter().collect();
    let c = py.detach(|| touchstone_eval::clustering::cluster_signals(&refs, name, k, &opts)).map_err(value_error)?;
    Ok(c.labels.into_iter().map(|l| l as i64).collect::<Vec<_>>().into_pyarray(py))
}

/// Loads a data spec into `(X, y, split, groups, class_names, channel_names, task, modalities)`:
/// `X` a `(n, C, T)` array when every case has one length, else a list of `(C, T_i)` arrays.
#[pyfunction]
fn load<'py>(py: Python<'py>, spec: &str) -> PyResult<Bound<'py, pyo3::types::PyDict>> {
    let ds = py.detach(|| touchstone_data::load(spec)).map_err(value_error)?;
    let d = pyo3::types::PyDict::new(py);
    let (c, t) = (ds.n_channels(), ds.max_len());
    let channel_major = |s: &Signal| -> Array2<f32> {
        let (len, c) = (s.len(), s.channels);
        Array2::from_shape_fn((c, len), |(ch, step)| s.data[step * c + ch])
    };
    if ds.min_len() == t {
        let mut x = numpy::ndarray::Array3::<f32>::zeros((ds.len(), c, t));
        for (i, s) in ds.samples.iter().enumerate() {
            x.index_axis_mut(numpy::ndarray::Axis(0), i).assign(&channel_major(&s.signal));
        }
        d.set_item("X", x.into_pyarray(py))?;
    } else {
        let list = PyList::empty(py);
        for s in &ds.samples {
            list.append(channel_major(&s.signal).into_pyarray(py))?;
        }
        d.set_item("X", list)?;
    }
    match ds.task {
        TaskKind::Regression => d.set_item("y", ds.real_targets().map_err(value_error)?.into_pyarray(py))?,
        TaskKind::Classification => {
            d.set_item("y", ds.labels().map_err(value_error)?.into_iter().map(|k| k as i64).collect::<Vec<_>>().into_pyarray(py))?
        }
        TaskKind::MultiLabel => {
            let hot = ds.multi_hot().map_err(value_error)?;
            d.set_item("y", Array2::from_shape_vec((ds.len(), ds.n_classes()), hot).map_err(value_error)?.into_pyarray(py))?
        }
    }
    if ds.has_own_split() {
        let split: Vec<i64> = ds.samples.iter().map(|s| i64::from(s.partition == Some(Partition::Test))).collect();
        d.set_item("split", split.into_pyarray(py))?;
    }
    if ds.samples.iter().any(|s| s.group.is_some()) {
        let groups: Vec<String> = ds.samples.iter().map(|s| s.group.clone().unwrap_or_default()).collect();
        d.set_item("groups", groups)?;
    }
    d.set_item("class_names", &ds.class_names)?;
    d.set_item("channel_names", &ds.channel_names)?;
    d.set_item("task", serde_json::to_value(ds.task).map_err(value_error)?.as_str().unwrap_or_default())?;
    d.set_item("modalities", ds.modalities.iter().map(|m| (m.name.clone(), m.channels.clone())).collect::<Vec<_>>())?;
    d.set_item("name", &ds.name)?;
    Ok(d)
}

/// Runs the experiment `command` (one of `experiments()`) with `options` (JSON) over its Rust
/// defaults and returns its report as JSON text: the `report.json` it wrote, field for field.
#[pyfunction]
fn experiment(py: Python<'_>, command: &str, options: &str, verbose: bool) -> PyResult<String> {
    let over: serde_json::Value = serde_json::from_str(options).map_err(value_error)?;
    let report = with_notes(verbose, || match command {
        "cv" => run_cv(py, &over),
        _ => py.detach(|| table::run_json(command, &over)).map_err(value_error),
    })?;
    Ok(report.to_string())
}

/// `cv`, whose folds run as interpreters of their own when `jobs` > 1 (burn's generator is one
/// per process): the one experiment that needs the front door's help.
fn run_cv(py: Python<'_>, over: &serde_json::Value) -> PyResult<serde_json::Value> {
    let o = table::options_of::<table::Cv>(over).map_err(value_error)?;
    let python = py.import("sys")?.getattr("executable")?.extract::<String>()?;
    let launch = |k: usize| -> anyhow::Result<()> {
        let mut fold_options = over.clone();
        if let Some(m) = fold_options.as_object_mut() {
            m.remove("jobs");
            m.insert("fold".into(), k.into());
        }
        let out = std::process::Command::new(&python)
            .args(["-c", "import sys, touchstone._experiments as e, json; e._run('cv', False, **json.loads(sys.argv[1]))"])
            .arg(fold_options.to_string())
            .stdin(std::process::Stdio::null())
            .output()?;
        if !out.status.success() {
            let err = String::from_utf8_lossy(&out.stderr);
            anyhow::bail!("{}", err.lines().rev().find(|l| !l.trim().is_empty()).unwrap_or("the fold process failed"));
        }
        Ok(())
    };
    let outcome = py.detach(|| protocol::cv(&o, Some(&launch), |_, _| {})).map_err(value_error)?;
    serde_json::to_value(outcome).map_err(value_error)
}

/// The `touchstone` command line (the binary's, from `touchstone_cli`) run in this process:
/// `argv` as `sys.argv` (its first item the program's name), `relaunch` the command that starts
/// it again (for `cv --jobs`' fold processes). Returns the exit status. Its progress and error
/// lines go to stderr, its output to stdout, as the binary's do.
#[pyfunction]
fn cli_main(py: Python<'_>, argv: Vec<String>, relaunch: Vec<String>) -> i32 {
    touchstone_data::set_notes(true);
    let args = argv.into_iter().map(std::ffi::OsString::from).collect();
    let relaunch = relaunch.into_iter().map(std::ffi::OsString::from).collect();
    py.detach(|| touchstone_cli::main_with(args, relaunch))
}

/// Every experiment: `(name, required fields, defaults as JSON)`, the defaults being the Rust
/// options' `Default` (the CLI's), which the Python functions take as their keyword defaults.
#[pyfunction]
fn experiments() -> Vec<(String, Vec<String>, String)> {
    table::EXPERIMENTS.iter().map(|e| (e.name.to_string(), e.required.iter().map(|r| r.to_string()).collect(), (e.defaults)().to_string())).collect()
}

/// The registered method names: `(name, kind, learns classes, learns values, help)`.
#[pyfunction]
fn methods() -> Vec<(String, String, bool, bool, String)> {
    touchstone_eval::methods::METHODS
        .iter()
        .map(|m| {
            let kind = if m.kind == touchstone_eval::methods::Kind::Deep { "deep" } else { "classical" };
            (m.name.to_string(), kind.to_string(), m.classes, m.values, m.help.to_string())
        })
        .collect()
}

/// Whether the registry's method `name` draws anything at random (every deep model does; of the
/// classical methods, the registry's `seeded` flag says).
#[pyfunction]
fn is_seeded(name: &str) -> bool {
    touchstone_models::classical::is_seeded(name)
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Model>()?;
    m.add_class::<Stream>()?;
    m.add_class::<Classical>()?;
    m.add_function(wrap_pyfunction!(fit_deep, m)?)?;
    m.add_function(wrap_pyfunction!(adapt_deep, m)?)?;
    m.add_function(wrap_pyfunction!(line_chart, m)?)?;
    m.add_function(wrap_pyfunction!(fit_classical, m)?)?;
    m.add_function(wrap_pyfunction!(is_seeded, m)?)?;
    m.add_function(wrap_pyfunction!(cluster, m)?)?;
    m.add_function(wrap_pyfunction!(export_onnx, m)?)?;
    m.add_function(wrap_pyfunction!(load, m)?)?;
    m.add_function(wrap_pyfunction!(experiment, m)?)?;
    m.add_function(wrap_pyfunction!(experiments, m)?)?;
    m.add_function(wrap_pyfunction!(methods, m)?)?;
    m.add_function(wrap_pyfunction!(cli_main, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    touchstone_data::set_notes(false);
    Ok(())
}
