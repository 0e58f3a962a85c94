//! PUTany (ANYmal foot force/torque, 8 terrains) pickles, as the HAPTR reference code reads them.
//!
//! A Python pickle of a dict whose keys `train`, `val` and `test` each hold a list of dicts
//! `{"signal": (T, 6) float array, "label": int, ...}` (other keys such as `friction`,
//! `signal_stats` and `classes_weights` are ignored). Signals may be numpy arrays (float32 or
//! float64) or nested lists. `train` and `val` form the train partition, `test` the test one.
//! Channels are `Fx, Fy, Fz, Tx, Ty, Tz`, modalities `force` and `torque`.

use crate::dataset::MAX_UNNAMED_CLASSES;
use crate::dataset::{Dataset, Modality, Partition, Sample, Signal, Target, TaskKind};
use crate::error::{DataError, Result};
use crate::spec::DataSpec;
use serde_pickle::{DeOptions, HashableValue, Value};
use std::path::Path;

/// Loads `putany:PATH` (see the module docs for the layout and options).
pub fn load(spec: &DataSpec) -> Result<Dataset> {
    spec.check_options(&[])?;
    let path = &spec.path;
    let bytes = crate::io::read_bounded(path, crate::io::max_input_bytes())?;
    // numpy arrays pickle as calls to numpy globals; keep them as raw tuples and decode below.
    let value = serde_pickle::value_from_slice(&bytes, DeOptions::new().replace_unresolved_globals())
        .map_err(|e| DataError::format(path, format!("not a readable pickle: {e}")))?;
    let Value::Dict(top) = value else {
        return Err(DataError::format(path, "expected a dict with keys train/val/test"));
    };
    let mut samples = Vec::new();
    let mut max_label = 0usize;
    let mut found = false;
    for (key, part) in [("train", Partition::Train), ("val", Partition::Train), ("test", Partition::Test)] {
        let Some(list) = top.get(&HashableValue::String(key.into())) else { continue };
        found = true;
        let Value::List(items) = list else {
            return Err(DataError::format(path, format!("`{key}` is not a list")));
        };
        for (i, item) in items.iter().enumerate() {
            let at = format!("{key}[{i}]");
            let Value::Dict(d) = item else {
                return Err(DataError::format(path, format!("{at} is not a dict")));
            };
            let get = |k: &str| d.get(&HashableValue::String(k.into())).ok_or_else(|| DataError::format(path, format!("{at} has no `{k}`")));
            let label = match get("label")? {
                Value::I64(v) if *v >= 0 => *v as usize,
                Value::Int(v) => v.to_string().parse::<usize>().map_err(|_| DataError::format(path, format!("{at}.label is not a class index")))?,
                // numpy globals are not run, so a numpy scalar (np.int64(3)) arrives as None.
                Value::None => {
                    return Err(DataError::format(
                        path,
                        format!("{at}.label is a numpy scalar or None: store labels as Python ints (`int(label)`) when pickling"),
                    ))
                }
                v => return Err(DataError::format(path, format!("{at}.label: expected a non-negative int, found {v:?}"))),
            };
            if label >= MAX_UNNAMED_CLASSES {
                return Err(DataError::format(path, format!("{at}.label = {label}: at most {MAX_UNNAMED_CLASSES} classes are numbered")));
            }
            max_label = max_label.max(label);
            let signal = to_signal(get("signal")?, path, &at)?;
            if signal.channels != 6 {
                return Err(DataError::format(path, format!("{at}.signal has {} channels, expected 6 (Fx..Tz)", signal.channels)));
            }
            samples.push(Sample { signal, target: Target::Class(label), group: None, partition: Some(part), streams: Vec::new() });
        }
    }
    if !found {
        return Err(DataError::format(path, "the dict has none of the keys train, val, test"));
    }
    Ok(Dataset {
        name: "putany".into(),
        samples,
        channel_names: ["Fx", "Fy", "Fz", "Tx", "Ty", "Tz"].iter().map(|s| s.to_string()).collect(),
        modalities: vec![Modality { name: "force".into(), channels: vec![0, 1, 2] }, Modality { name: "torque".into(), channels: vec![3, 4, 5] }],
        class_names: (0..=max_label).map(|k| k.to_string()).collect(),
        task: TaskKind::Classification,
        streams: Vec::new(),
        rate_hz: None,
    })
}

fn num(v: &Value) -> Option<f32> {
    match v {
        Value::F64(f) => Some(*f as f32),
        Value::I64(i) => Some(*i as f32),
        _ => None,
    }
}

/// A `(T, C)` signal from a nested list or from a decoded numpy array.
fn to_signal(v: &Value, path: &Path, at: &str) -> Result<Signal> {
    let bad = |msg: String| DataError::format(path, format!("{at}.signal: {msg}"));
    match v {
        Value::List(rows) | Value::Tuple(rows) if rows.first().map(|r| matches!(r, Value::List(_) | Value::Tuple(_))) == Some(true) => {
            let mut data = Vec::new();
            let mut c = None;
            for (t, r) in rows.iter().enumerate() {
                let (Value::List(r) | Value::Tuple(r)) = r else { return Err(bad(format!("row {t} is not a list"))) };
                if *c.get_or_insert(r.len()) != r.len() {
                    return Err(bad(format!("row {t} has {} values, row 0 has {}", r.len(), c.unwrap())));
                }
                for x in r {
                    let x = num(x).filter(|x| x.is_finite()).ok_or_else(|| bad(format!("row {t}: non-numeric or non-finite value")))?;
                    data.push(x);
                }
            }
            Ok(Signal::new(data, c.unwrap_or(0).max(1)))
        }
        other => match numpy_array(other) {
            Some(Ok(signal)) => Ok(signal),
            Some(Err(msg)) => Err(bad(msg)),
            // serde-pickle's memo keeps the object before numpy's state was set, so an array
            // pickled a second time (the same object in two places) reads as None.
            None if matches!(other, Value::None) => {
                Err(bad("None, or a numpy array that appeared earlier in the pickle (pickle stores it once): store a copy (`signal.copy()`)".into()))
            }
            None => Err(bad("expected a (T, C) numpy float array or nested list".into())),
        },
    }
}

/// Decodes the state tuple numpy's `ndarray.__reduce__` leaves after an unresolved-global load:
/// `(version, shape, dtype_state, fortran_order, raw_bytes)`, possibly nested in the REDUCE.
/// `None` if `v` holds no array; `Some(Err)` says what is wrong with the array it holds. The dtype
/// state keeps the byte order but not the kind (numpy's `dtype('f4')` call is not run), so the
/// element size comes from the bytes and integer arrays are told apart by their bit patterns.
fn numpy_array(v: &Value) -> Option<std::result::Result<Signal, String>> {
    fn find_state(v: &Value) -> Option<(&Vec<Value>, &Value, &Vec<u8>)> {
        match v {
            Value::Tuple(items) | Value::List(items) => {
                if items.len() == 5 {
                    if let (Value::Tuple(shape), Value::Bytes(raw)) = (&items[1], &items[4]) {
                        return Some((shape, &items[2], raw));
                    }
                }
                items.iter().find_map(find_state)
            }
            _ => None,
        }
    }
    let (shape, dtype, raw) = find_state(v)?;
    Some((|| {
        let dims: Vec<usize> =
            shape.iter().map(|d| num(d).filter(|x| *x >= 0.0 && *x < 1e12).map(|x| x as usize)).collect::<Option<_>>().ok_or("bad shape")?;
        let n = match dims[..] {
            [t, c] if t > 0 && c > 0 => t.checked_mul(c).ok_or("shape too large")?,
            _ => return Err(format!("a numpy array of shape {dims:?}, expected (T, C) with T, C > 0")),
        };
        if let Value::Tuple(d) = dtype {
            if let Some(Value::String(order)) = d.get(1) {
                if order == ">" {
                    return Err("a big-endian numpy array: convert it with `.astype('<f4')` before pickling".into());
                }
            }
        }
        // Small integers read as floats are subnormal or zero (judged in the stored precision):
        // no sensor records only those.
        let (data, ints_as_floats): (Vec<f32>, bool) = match raw.len().checked_div(n) {
            Some(4) if raw.len() == 4 * n => {
                let v: Vec<f32> = raw.chunks_exact(4).map(|b| f32::from_le_bytes(b.try_into().unwrap())).collect();
                let ints = v.iter().any(|x| *x != 0.0) && v.iter().all(|x| *x == 0.0 || x.is_subnormal());
                (v, ints)
            }
            Some(8) if raw.len() == 8 * n => {
                let v: Vec<f64> = raw.chunks_exact(8).map(|b| f64::from_le_bytes(b.try_into().unwrap())).collect();
                let ints = v.iter().any(|x| *x != 0.0) && v.iter().all(|x| *x == 0.0 || x.is_subnormal());
                (v.into_iter().map(|x| x as f32).collect(), ints)
            }
            _ => return Err(format!("{} bytes for shape {dims:?}: expected a float32 or float64 array", raw.len())),
        };
        if ints_as_floats {
            return Err("looks like an integer numpy array: convert it with `.astype(np.float32)` before pickling".into());
        }
        if let Some(i) = data.iter().position(|x| !x.is_finite()) {
            return Err(format!("value at row {}, column {} is {}: every model here needs finite signals", i / dims[1], i % dims[1], data[i]));
        }
        Ok(Signal::new(data, dims[1]))
    })())
}
