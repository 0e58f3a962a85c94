//! `touchstone adapt`: a trained classifier learns new labelled data on the robot — new classes
//! or more of known ones — replaying its exemplar memory so it keeps the classes it knew
//! (`touchstone_models::adapt`). The report says what adaptation bought and what it cost: the
//! accuracy before and after on a held-out part of the new data (whole recordings) and on the
//! base model's own held-out data, and how well the base model's novelty score had flagged the
//! new classes as unknown.

use crate::protocol::{held_out, load_classification, lock_out, refuse_out_over_input, train_test};
use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;
use touchstone_data::{io, Dataset};
use touchstone_models::adapt::{AdaptOptions, Adaptation};
use touchstone_models::infer::{Prediction, WindowClassifier};
use touchstone_models::{AnyModel, TrainedModel};

/// `touchstone adapt`'s options.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, clap::Args)]
pub struct AdaptRunOptions {
    /// The trained model's folder (left as it is).
    #[arg(long)]
    pub model: PathBuf,
    /// Data spec of the new labelled windows, FORMAT:PATH[?key=value&...] (the model's raw channels).
    #[arg(long)]
    pub data: String,
    /// Output folder: the adapted model (a model folder like any other) and report.json.
    #[arg(long, value_parser = clap::builder::TypedValueParser::map(clap::builder::OsStringValueParser::new(), PathBuf::from))]
    pub out: PathBuf,
    /// Epochs over the new windows and the replayed exemplars (one cosine schedule, last epoch
    /// kept; default: enough for about 3,000 optimiser steps, 5 to 200 epochs).
    #[arg(long)]
    pub epochs: Option<usize>,
    /// Seeds the split, the head's new columns, shuffles and dropout.
    #[arg(long, default_value_t = AdaptOptions::default().seed)]
    pub seed: u64,
    /// Peak learning rate (default: twice the base model's).
    #[arg(long)]
    pub lr: Option<f64>,
    /// Pull toward the base model's weights, λ of λ/2 ‖θ − θ_base‖² (L2-SP; HAPTR and HAPTR2,
    /// whose fast engine applies it; 0: none).
    #[arg(long, default_value_t = AdaptOptions::default().anchor)]
    pub anchor: f32,
    /// Weight λ of the distillation toward the base model's outputs over its classes (on the
    /// replayed exemplars, temperature 2; HAPTR and HAPTR2, whose fast engine applies it; 0: none).
    #[arg(long, default_value_t = AdaptOptions::default().distill)]
    pub distill: f32,
    /// Fraction of the new data's recordings held out to test on (0: adapt on all of it and
    /// report no new-data accuracy).
    #[arg(long, default_value_t = AdaptRunOptions::default().holdout)]
    pub holdout: f64,
    /// Fraction of the remaining recordings held out to validate and recalibrate the novelty
    /// threshold (0: keep the base model's threshold).
    #[arg(long, default_value_t = AdaptOptions::default().val_fraction)]
    pub val_fraction: f64,
    /// Data spec of the base model's test data (default: the spec the base was trained on, its
    /// held-out part; `none` to skip).
    #[arg(long)]
    pub base_data: Option<String>,
    /// Draw progress bars (where stderr is a terminal).
    #[arg(skip = std::io::IsTerminal::is_terminal(&std::io::stderr()))]
    #[serde(skip)]
    pub show_progress: bool,
}

impl Default for AdaptRunOptions {
    fn default() -> Self {
        let d = AdaptOptions::default();
        AdaptRunOptions {
            model: PathBuf::new(),
            data: String::new(),
            out: PathBuf::new(),
            epochs: d.epochs,
            seed: d.seed,
            lr: None,
            anchor: d.anchor,
            distill: d.distill,
            holdout: 0.2,
            val_fraction: d.val_fraction,
            base_data: None,
            show_progress: false,
        }
    }
}

/// Accuracies of the model before and after adaptation on one test set.
#[derive(Debug, Clone, Serialize)]
pub struct BeforeAfter {
    /// Where the windows come from.
    pub data: String,
    /// Test windows.
    pub windows: usize,
    /// The base model's accuracy (windows of classes it does not know count as errors).
    pub accuracy_before: f64,
    /// The adapted model's accuracy.
    pub accuracy_after: f64,
    /// Accuracy per class after adaptation, in the adapted model's class order (`null`: no
    /// window of that class in this set).
    pub class_accuracy_after: Vec<Option<f64>>,
}

/// `adapt`'s report (`OUT/report.json`).
#[derive(Debug, Clone, Serialize)]
pub struct AdaptReport {
    /// The base model's folder.
    pub base_model: String,
    /// The registry name.
    pub model: String,
    /// Classes before, in output order.
    pub classes_before: Vec<String>,
    /// Classes after (the base's, then those added).
    pub classes_after: Vec<String>,
    /// What was trained, on what, for how long (also the last of model.json's `adaptations`).
    pub adaptation: Adaptation,
    /// The new data's held-out recordings (absent with `--holdout 0`).
    pub new_data: Option<BeforeAfter>,
    /// The base model's held-out data (absent when it cannot be read, or `--base-data none`).
    pub base_data: Option<BeforeAfter>,
    /// The base model's novelty score on the new data's held-out windows of classes it did not
    /// know against the base test windows: AUROC (absent without both).
    pub novelty_auroc: Option<f64>,
    /// The same, each recording's windows judged as a stream of it would judge them (the score
    /// smoothed over the model's default span: `predict --novelty-window`); absent for a model
    /// whose stream judges each window alone.
    pub novelty_auroc_stream: Option<f64>,
}

/// AUROC of the novelty scores of predictions of new classes against those of known ones
/// (None where a score is missing or not finite).
fn novelty_auroc(new: &[Prediction], known: &[Prediction]) -> Option<f64> {
    let scores: Vec<f64> = new.iter().chain(known).map(|p| p.novelty.map_or(f64::NAN, f64::from)).collect();
    let truth: Vec<bool> = new.iter().map(|_| true).chain(known.iter().map(|_| false)).collect();
    scores.iter().all(|s| s.is_finite()).then(|| touchstone_data::metrics::roc_auc(&scores, &truth)).flatten()
}

fn accuracy(model: &TrainedModel, ds: &Dataset) -> Result<(f64, Vec<Option<f64>>)> {
    let predictions = model.predict_samples(&ds.samples)?;
    let names = &model.manifest.class_names;
    let mut per = vec![(0usize, 0usize); names.len()];
    let mut right = 0;
    for (p, s) in predictions.iter().zip(&ds.samples) {
        let truth = &ds.class_names[s.target.class().context("a window without a class")?];
        let hit = &names[p.class_index] == truth;
        right += hit as usize;
        if let Some(k) = names.iter().position(|n| n == truth) {
            per[k].0 += hit as usize;
            per[k].1 += 1;
        }
    }
    let per = per.into_iter().map(|(h, n)| (n > 0).then(|| h as f64 / n as f64)).collect();
    Ok((right as f64 / ds.len().max(1) as f64, per))
}

fn before_after(base: &TrainedModel, after: &TrainedModel, ds: &Dataset, data: &str) -> Result<BeforeAfter> {
    let (accuracy_before, _) = accuracy(base, ds)?;
    let (accuracy_after, class_accuracy_after) = accuracy(after, ds)?;
    Ok(BeforeAfter { data: data.into(), windows: ds.len(), accuracy_before, accuracy_after, class_accuracy_after })
}

/// The base model's held-out data: `--base-data`, else the spec it was trained on, its hold-out
/// reproduced. `None` (with a note) when that cannot be read.
fn base_test(base: &TrainedModel, spec: Option<&str>) -> Option<(Dataset, String)> {
    let spec = spec.unwrap_or(&base.manifest.data_spec);
    if spec == "none" {
        return None;
    }
    let read = || -> Result<Dataset> {
        let ds = load_classification(spec)?;
        base.check_compatible(&ds)?;
        held_out(base.holdout(), &ds, spec, "test")
    };
    match read() {
        Ok(ds) => Some((ds, format!("{spec} (test)"))),
        Err(e) => {
            touchstone_data::note!("note: no base-model accuracy: its test data {spec}: {e:#}");
            None
        }
    }
}

/// `adapt`: the base model continued on DATA → OUT (the adapted folder and report.json, one commit).
pub fn run(o: &AdaptRunOptions) -> Result<AdaptReport> {
    refuse_out_over_input(&o.out, &o.data)?;
    if o.out == o.model {
        bail!("--out {}: the base model's own folder; adapt writes a new folder and leaves the base as it is", o.out.display());
    }
    let any = AnyModel::load(&o.model)?;
    let base = match &any {
        AnyModel::Deep(m) => m,
        AnyModel::Classical(m) => {
            bail!("{}: {} is a classical method; adapt continues the training of deep classifiers", o.model.display(), m.manifest.model)
        }
    };
    // One class is the common case here (a new terrain), so not `load_classification`'s two.
    let ds = touchstone_data::load(&o.data)?;
    if ds.task != touchstone_data::TaskKind::Classification {
        bail!("{}: adapt needs one class per window, the data has {:?} targets", o.data, ds.task);
    }
    base.check_compatible(&ds)?;
    let (adapt_part, test_part) = if o.holdout > 0.0 {
        let (tr, te, _) = train_test(&ds, o.holdout, o.seed)?;
        (tr, Some(te))
    } else {
        (ds, None)
    };
    let base_test = base_test(base, o.base_data.as_deref());
    let _lock = lock_out(&o.out)?;
    let opts = AdaptOptions {
        epochs: o.epochs,
        seed: o.seed,
        lr: o.lr,
        anchor: o.anchor,
        distill: o.distill,
        val_fraction: o.val_fraction,
        data_spec: o.data.clone(),
        show_progress: o.show_progress,
    };
    touchstone_data::note!("adapting {} on {} windows of {} classes", base.manifest.model, adapt_part.len(), adapt_part.n_classes());
    let adapted = touchstone_models::adapt(base, &adapt_part, &opts)?;
    let after = &adapted.model;
    let new_data = test_part.as_ref().map(|t| before_after(base, after, t, &format!("{} (held out)", o.data))).transpose()?;
    let base_data = base_test.as_ref().map(|(t, d)| before_after(base, after, t, d)).transpose()?;
    let (novelty_auroc, novelty_auroc_stream) = match (&test_part, &base_test) {
        (Some(t), Some((b, _))) => {
            let known = &base.manifest.class_names;
            let unseen: Vec<_> = t.samples.iter().filter(|s| s.target.class().is_some_and(|c| !known.contains(&t.class_names[c]))).cloned().collect();
            let (new_p, known_p) = (base.predict_samples(&unseen)?, base.predict_samples(&b.samples)?);
            // The same recordings judged as a stream of each would be (a model that smooths).
            let stream = WindowClassifier::for_recorded(&any, None, "").ok().filter(|w| w.novelty_window() > 1).and_then(|mut window| {
                let (mut new_s, mut known_s) = (new_p.clone(), known_p.clone());
                window.judge_recorded(&unseen, &mut new_s);
                window.judge_recorded(&b.samples, &mut known_s);
                novelty_auroc(&new_s, &known_s)
            });
            (novelty_auroc(&new_p, &known_p), stream)
        }
        _ => (None, None),
    };
    let report = AdaptReport {
        base_model: o.model.display().to_string(),
        model: base.manifest.model.clone(),
        classes_before: base.manifest.class_names.clone(),
        classes_after: after.manifest.class_names.clone(),
        adaptation: adapted.record.clone(),
        new_data,
        base_data,
        novelty_auroc,
        novelty_auroc_stream,
    };
    io::commit_folder(&o.out, |stage| {
        after.save(stage)?;
        io::write_json_atomic(&stage.join("report.json"), &report)?;
        io::write_atomic(&stage.join("report.md"), markdown(&report).as_bytes())?;
        Ok::<(), anyhow::Error>(())
    })?;
    Ok(report)
}

impl AdaptReport {
    /// The classes added, comma-separated (`none`).
    fn added(&self) -> String {
        let a = &self.adaptation.classes_added;
        if a.is_empty() {
            "none".into()
        } else {
            a.join(", ")
        }
    }

    /// One line: what was learnt from what, how long it took, and the accuracies before → after.
    pub fn summary(&self) -> String {
        let a = &self.adaptation;
        let acc = |t: &Option<BeforeAfter>, what: &str| {
            t.as_ref().map_or(String::new(), |t| format!("; {what} accuracy {:.4} -> {:.4}", t.accuracy_before, t.accuracy_after))
        };
        format!(
            "{}: {} classes -> {} (added {}), {} new + {} replayed windows, {} epochs in {:.2} s{}{}",
            self.model,
            self.classes_before.len(),
            self.classes_after.len(),
            self.added(),
            a.adapt_windows,
            a.replayed_windows,
            a.epochs,
            a.adapt_s,
            acc(&self.new_data, "new data"),
            acc(&self.base_data, "base data")
        )
    }
}

fn markdown(r: &AdaptReport) -> String {
    let a = &r.adaptation;
    let mut s = format!(
        "# Adaptation of {} ({})\n\nClasses {} → {} (added: {}). {} new windows and {} replayed exemplars, {} epochs at peak lr {}, seed {}: {:.2} s.\n\n",
        r.base_model,
        r.model,
        r.classes_before.len(),
        r.classes_after.len(),
        r.added(),
        a.adapt_windows,
        a.replayed_windows,
        a.epochs,
        a.lr,
        a.seed,
        a.adapt_s
    );
    s += "| test set | windows | accuracy before | accuracy after |\n|---|---|---|---|\n";
    for t in [&r.new_data, &r.base_data].into_iter().flatten() {
        s += &format!("| {} | {} | {:.3} | {:.3} |\n", t.data, t.windows, t.accuracy_before, t.accuracy_after);
    }
    if let Some(auc) = r.novelty_auroc {
        s += &format!("\nThe base model's novelty score told the new classes' held-out windows from its own test windows with AUROC {auc:.3}");
        s += &match r.novelty_auroc_stream {
            Some(stream) => format!(" ({stream:.3} with each recording judged as a stream of it would be).\n"),
            None => ".\n".into(),
        };
    }
    s
}
