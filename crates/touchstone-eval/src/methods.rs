//! The one registry of method names, deep and classical: each name, what it is, which targets
//! it learns, and its constructor. `--model` / `--methods` help and the README's model list come
//! from here.

use anyhow::{bail, Result};
use touchstone_classic::method::{ClassicalMethod, Fitted, CLASSICAL as CLASSICAL_ROWS};
use touchstone_data::learn::{Predict, PredictValue, Standardised};
use touchstone_data::transform::Standardizer;
use touchstone_data::{Dataset, TaskKind};
use touchstone_models::registry::MODELS;
use touchstone_models::{fit, FitOptions, ModelName, TrainConfig};

/// Whether a method is a burn network (trained by the training loop) or a classical one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// A burn network (a `MODELS` row).
    Deep,
    /// A classical method (`touchstone-classic`).
    Classical,
}

/// One registered method.
#[derive(Debug, Clone, Copy)]
pub struct Method {
    /// The name `compare --methods` and `--model` take.
    pub name: &'static str,
    /// Deep or classical.
    pub kind: Kind,
    /// Learns class labels (`compare` on a classification set).
    pub classes: bool,
    /// Learns a real-valued target (`compare` on a regression set).
    pub values: bool,
    /// One line for the help and the README's table.
    pub help: &'static str,
}

/// The classical methods of the CLI contract (`touchstone_classic::method::CLASSICAL`), in
/// the order help lists them (after the deep models of `touchstone_models::registry::MODELS`).
const CLASSICAL: [Method; CLASSICAL_ROWS.len()] = {
    let mut all = [Method { name: "", kind: Kind::Classical, classes: false, values: false, help: "" }; CLASSICAL_ROWS.len()];
    let mut i = 0;
    while i < CLASSICAL_ROWS.len() {
        let r = &CLASSICAL_ROWS[i];
        all[i] = Method { name: r.name, kind: Kind::Classical, classes: r.classes, values: r.values, help: r.help };
        i += 1;
    }
    all
};

const ALL: [Method; MODELS.len() + CLASSICAL.len()] = {
    let mut all = [CLASSICAL[0]; MODELS.len() + CLASSICAL.len()];
    let mut i = 0;
    while i < MODELS.len() {
        let m = &MODELS[i];
        all[i] = Method { name: m.name, kind: Kind::Deep, classes: m.classes, values: m.values, help: m.help };
        i += 1;
    }
    let mut j = 0;
    while j < CLASSICAL.len() {
        all[MODELS.len() + j] = CLASSICAL[j];
        j += 1;
    }
    all
};

/// Every method name of the CLI contract, in the order help lists them: the deep models of the
/// model table (`touchstone_models::registry::MODELS`), then the classical methods.
pub const METHODS: &[Method] = &ALL;

/// The registered method of this name, or an error listing them all.
pub fn lookup(name: &str) -> Result<&'static Method> {
    match METHODS.iter().find(|m| m.name == name) {
        Some(m) => Ok(m),
        None => bail!("unknown method `{name}`: expected one of {}", names(|_| true).join(", ")),
    }
}

/// The names of the methods `keep` accepts.
pub fn names(keep: impl Fn(&Method) -> bool) -> Vec<&'static str> {
    METHODS.iter().filter(|m| keep(m)).map(|m| m.name).collect()
}

/// Whether `name` is a classical (non-burn) method.
pub fn is_classical(name: &str) -> bool {
    METHODS.iter().any(|m| m.name == name && m.kind == Kind::Classical)
}

impl Method {
    /// Whether this method learns the target of a dataset of this kind.
    pub fn learns(&self, task: TaskKind) -> bool {
        match task {
            TaskKind::Classification => self.classes,
            TaskKind::Regression => self.values,
            TaskKind::MultiLabel => false,
        }
    }

    /// Fits a classifier on `train` (classical methods on per-channel standardised inputs unless
    /// `raw`; deep ones with `train`'s automatic epochs unless `epochs` is given).
    pub fn fit_classes(
        &self,
        train: &Dataset,
        data_spec: &str,
        seed: u64,
        raw: bool,
        epochs: Option<usize>,
    ) -> Result<Box<dyn Predict + Send + Sync>> {
        Ok(match fit_classical(self.name, seed, train, raw, |m, d| m.fit_classes(d))? {
            Some(m) => Box::new(m),
            None => Box::new(fit(train, &deep_defaults(self.name, data_spec, seed, epochs)?, None)?),
        })
    }

    /// Fits a regressor on `train`: ROCKET / MiniROCKET with ridge regression, KNN-DTW with the
    /// neighbours' mean, a burn model with one output.
    pub fn fit_values(
        &self,
        train: &Dataset,
        data_spec: &str,
        seed: u64,
        raw: bool,
        epochs: Option<usize>,
    ) -> Result<Box<dyn PredictValue + Send + Sync>> {
        Ok(match fit_classical(self.name, seed, train, raw, |m, d| m.fit_values(d))? {
            Some(m) => Box::new(m),
            None => Box::new(fit(train, &deep_defaults(self.name, data_spec, seed, epochs)?, None)?),
        })
    }
}

/// `train`'s defaults (epochs, batch and patience chosen from the data unless `epochs` is given)
/// for a deep model in an experiment that sets nothing else (`compare`).
fn deep_defaults(name: &str, data_spec: &str, seed: u64, epochs: Option<usize>) -> Result<FitOptions> {
    Ok(FitOptions {
        model: ModelName::parse(name)?,
        train: TrainConfig { seed, epochs: epochs.unwrap_or(0), batch_size: 0, patience: 0, ..TrainConfig::default() },
        data_spec: data_spec.to_string(),
        show_progress: std::io::IsTerminal::is_terminal(&std::io::stderr()),
        latency_calls: 0,
        dropout: None,
        max_memory_gib: touchstone_models::fit::DEFAULT_MAX_MEMORY_GIB,
        exemplars: touchstone_models::adapt::DEFAULT_PER_CLASS,
        false_alarm_rate: touchstone_models::artifact::Novelty::DEFAULT_FALSE_ALARM_RATE,
        features: None,
    })
}

/// The registry's classical method `name` fitted by `fit` on `train`, on per-channel standardised
/// inputs (training-split statistics, as the deep models' pipeline does) unless `raw` (as aeon
/// and the published UCR/UEA figures); None for a deep model's name.
fn fit_classical(
    name: &str,
    seed: u64,
    train: &Dataset,
    raw: bool,
    fit: impl Fn(&ClassicalMethod, &Dataset) -> touchstone_data::Result<Fitted>,
) -> Result<Option<Standardised<Fitted>>> {
    let Some(method) = ClassicalMethod::named(name, seed) else { return Ok(None) };
    let scaler = if raw { Standardizer::identity(train.n_channels()) } else { Standardizer::fit(train) };
    let model = if raw { fit(&method, train)? } else { fit(&method, &scaler.apply_dataset(train)?)? };
    Ok(Some(Standardised { scaler, model }))
}

/// `--model` / `--methods` help: every name with its one-line description.
pub fn help(keep: impl Fn(&Method) -> bool) -> String {
    METHODS.iter().filter(|m| keep(m)).map(|m| format!("{}: {}", m.name, m.help)).collect::<Vec<_>>().join("; ")
}

/// `--model`'s help: every deep model name, from the registry.
pub fn deep_model_help() -> String {
    format!("Model name. {}", help(|m| m.kind == Kind::Deep))
}

/// `train --model`'s help: every method name (deep models, then the classical methods, which
/// `train` fits into a model folder too), from the registry.
pub fn model_help() -> String {
    format!("Model name. {}", help(|_| true))
}

/// `--methods`' help: every method name, from the registry.
pub fn methods_help() -> String {
    format!("Comma-separated method names. {}", help(|_| true))
}

/// The README's model table (Markdown), generated from the registry.
pub fn markdown_table() -> String {
    let mut s = String::from("| name | kind | classes | real target | what it is |\n|---|---|---|---|---|\n");
    for m in METHODS {
        let yes = |b: bool| if b { "yes" } else { "" };
        let kind = if m.kind == Kind::Deep { "deep (burn)" } else { "classical" };
        s += &format!("| `{}` | {kind} | {} | {} | {} |\n", m.name, yes(m.classes), yes(m.values), m.help);
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn deep_names_are_exactly_the_models_crates() {
        assert_eq!(names(|m| m.kind == Kind::Deep), touchstone_models::registry::MODEL_NAMES.to_vec());
        for m in METHODS.iter().filter(|m| m.kind == Kind::Deep) {
            assert_eq!(touchstone_models::ModelName::parse(m.name).unwrap().as_str(), m.name);
        }
    }

    #[test]
    fn every_name_is_unique_and_learns_something() {
        let mut all = names(|_| true);
        let n = all.len();
        all.sort();
        all.dedup();
        assert_eq!(all.len(), n);
        assert!(METHODS.iter().all(|m| m.classes || m.values));
        assert!(lookup("bogus").unwrap_err().to_string().contains("unknown method `bogus`"));
    }
}
