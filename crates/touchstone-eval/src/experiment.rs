//! One shape for every experiment: options (`Default + Serialize + Deserialize`, clap's flags,
//! documented fields) → [`Experiment::run`] → a typed report (`Serialize`, written to the output
//! folder as `report.json`).
//!
//! The CLI flattens each experiment's options into its subcommand with clap; the Python package
//! reads [`EXPERIMENTS`] through its extension — each experiment's defaults
//! ([`Experiment::Options`]`::default()`) become its function's keyword defaults, so no default
//! is spelled twice — and runs them by name with [`run_json`].

use crate::{ablation, adapt, clustering, compare, demo, protocol, robustness, sim2real, simulate, sweep};
use anyhow::{bail, Result};
use serde::de::DeserializeOwned;
use serde::Serialize;
use serde_json::Value;

/// An experiment: its options, its report and the one call between them.
pub trait Experiment {
    /// The command's name: `touchstone NAME` (`simulate-gripper` is `simulate gripper`).
    const NAME: &'static str;
    /// The options' fields that have no default (the CLI requires them; Python takes them first,
    /// positionally).
    const REQUIRED: &'static [&'static str];
    /// What the experiment is asked; `Default` gives the CLI's defaults.
    type Options: Default + Serialize + DeserializeOwned;
    /// What it reports (the `report.json` it writes, where it writes one).
    type Report: Serialize;
    /// Runs the experiment.
    fn run(options: &Self::Options) -> Result<Self::Report>;
}

macro_rules! experiments {
    ($($ty:ident: $name:literal, [$($req:literal),*], $opts:ty, $report:ty, |$o:ident| $body:expr;)*) => {
        $(
            #[doc = concat!("`touchstone ", $name, "`.")]
            pub struct $ty;
            impl Experiment for $ty {
                const NAME: &'static str = $name;
                const REQUIRED: &'static [&'static str] = &[$($req),*];
                type Options = $opts;
                type Report = $report;
                fn run($o: &$opts) -> Result<$report> {
                    $body
                }
            }
        )*
        /// Every experiment, by name, for callers that hold options as JSON (the Python package).
        pub const EXPERIMENTS: &[Entry] = &[$(Entry::of::<$ty>()),*];
    };
}

experiments! {
    Train: "train", ["data", "model", "out"], protocol::TrainRunOptions, crate::AnyEvaluation, |o| protocol::train(&o.train, o.holdout);
    Eval: "eval", ["model", "data"], protocol::EvalOptions, crate::AnyEvaluation, |o| protocol::eval(o);
    Cv: "cv", ["data", "model", "out"], protocol::CvOptions, protocol::CvOutcome, |o| protocol::cv(o, None, |_, _| {});
    Sweep: "sweep", ["data", "model", "out", "grid"], sweep::SweepOptions, sweep::SweepOutcome, |o| sweep::run(o, None);
    Ablation: "ablation", ["data", "model", "out"], ablation::AblationOptions, ablation::AblationReport, |o| ablation::run(o);
    Sim2Real: "sim2real", ["data", "model", "out", "real"], sim2real::Sim2RealOptions, sim2real::Sim2RealReport, |o| sim2real::run(o);
    Compare: "compare", ["data", "methods", "out"], compare::CompareOptions, compare::CompareReport, |o| compare::run(o);
    Adapt: "adapt", ["model", "data", "out"], adapt::AdaptRunOptions, adapt::AdaptReport, |o| adapt::run(o);
    Robustness: "robustness", ["model", "data", "out"], robustness::RobustnessOptions, robustness::RobustnessReport, |o| robustness::run(o);
    Cluster: "cluster", ["data", "out"], clustering::ClusterRunOptions, clustering::ClusterReport, |o| clustering::cluster(o);
    Silhouette: "silhouette", ["data", "out"], clustering::SilhouetteOptions, clustering::SilhouetteReport, |o| clustering::silhouette(o);
    SimulateGripper: "simulate-gripper", ["out"], simulate::GripperOptions, simulate::SimulationReport, |o| simulate::gripper(o);
    SimulateTerrain: "simulate-terrain", ["out"], simulate::TerrainOptions, simulate::SimulationReport, |o| simulate::terrain(o);
    Demo: "demo", [], demo::DemoOptions, demo::DemoReport, |o| demo::run(o);
}

/// An experiment seen through JSON: its name, required fields, defaults and run.
pub struct Entry {
    /// [`Experiment::NAME`].
    pub name: &'static str,
    /// [`Experiment::REQUIRED`].
    pub required: &'static [&'static str],
    /// The defaults (`Options::default()`) as a JSON object.
    pub defaults: fn() -> Value,
    /// Runs with the JSON object's fields over the defaults ([`options_of`]); returns the
    /// report as JSON.
    pub run: fn(&Value) -> Result<Value>,
}

impl Entry {
    const fn of<E: Experiment>() -> Entry {
        Entry { name: E::NAME, required: E::REQUIRED, defaults: defaults_of::<E>, run: run_of::<E> }
    }
}

fn defaults_of<E: Experiment>() -> Value {
    serde_json::to_value(E::Options::default()).expect("options serialise to JSON")
}

fn run_of<E: Experiment>(over: &Value) -> Result<Value> {
    Ok(serde_json::to_value(E::run(&options_of::<E>(over)?)?)?)
}

/// `E`'s options from the JSON object `over`: every required field given, the others over the
/// defaults (an unknown one refused by name).
pub fn options_of<E: Experiment>(over: &Value) -> Result<E::Options> {
    for r in E::REQUIRED {
        if over.get(r).is_none_or(Value::is_null) {
            bail!("{}: `{r}` is required", E::NAME);
        }
    }
    with_overrides(&E::Options::default(), over).map_err(|e| anyhow::anyhow!("{}: {e}", E::NAME))
}

/// `defaults` with the fields of the JSON object `over` replaced (an unknown field is an error
/// that lists the known ones; a required field left out is one that names it).
pub fn with_overrides<T: Serialize + DeserializeOwned>(defaults: &T, over: &Value) -> Result<T> {
    let mut base = serde_json::to_value(defaults)?;
    let (Some(b), Some(o)) = (base.as_object_mut(), over.as_object()) else { bail!("options: expected a JSON object") };
    for (k, v) in o {
        if !b.contains_key(k) {
            bail!("unknown option `{k}`: expected one of {}", b.keys().map(String::as_str).collect::<Vec<_>>().join(", "));
        }
        b.insert(k.clone(), v.clone());
    }
    serde_json::from_value(base).map_err(|e| anyhow::anyhow!("options: {e}"))
}

/// The experiment of this name.
pub fn lookup(name: &str) -> Result<&'static Entry> {
    match EXPERIMENTS.iter().find(|e| e.name == name) {
        Some(e) => Ok(e),
        None => bail!("unknown experiment `{name}`: expected one of {}", EXPERIMENTS.iter().map(|e| e.name).collect::<Vec<_>>().join(", ")),
    }
}

/// Runs the experiment `name` with `over`'s fields over its defaults. Every required field must
/// be given.
pub fn run_json(name: &str, over: &Value) -> Result<Value> {
    (lookup(name)?.run)(over)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every required field is a field of the options, and has no meaningful default (an empty
    /// string, path or list): what the CLI requires is what Python takes positionally.
    #[test]
    fn required_fields_are_fields_without_defaults() {
        for e in EXPERIMENTS {
            let d = (e.defaults)();
            for r in e.required {
                let v = d.get(r).unwrap_or_else(|| panic!("{}: required `{r}` is no field", e.name));
                let empty = v.as_str().is_some_and(str::is_empty) || v.as_array().is_some_and(Vec::is_empty);
                assert!(empty, "{}: required `{r}` has a default {v}", e.name);
            }
        }
    }

    #[test]
    fn overrides_replace_fields_and_refuse_unknown_ones() {
        let d = protocol::TrainRunOptions::default();
        let o: protocol::TrainRunOptions = with_overrides(&d, &serde_json::json!({"seed": 7, "holdout": 0.3, "epochs": 2})).unwrap();
        assert_eq!((o.train.seed, o.holdout, o.train.epochs), (7, 0.3, Some(2)));
        assert_eq!(o.train.engine, d.train.engine);
        let e = with_overrides(&d, &serde_json::json!({"sed": 7})).unwrap_err().to_string();
        assert!(e.contains("unknown option `sed`") && e.contains("seed"), "{e}");
        let e = run_json("train", &serde_json::json!({"data": "ts:x"})).unwrap_err().to_string();
        assert!(e.contains("`model` is required"), "{e}");
        assert!(run_json("nope", &serde_json::json!({})).unwrap_err().to_string().contains("expected one of train"));
    }
}
