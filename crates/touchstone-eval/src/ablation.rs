//! `touchstone ablation`: the same model trained on each modality alone and on all of them.

use crate::evaluation::{Evaluation, TrainingSummary};
use crate::protocol::{fit_options, load_classification, train_test, TrainOptions, DEFAULT_HOLDOUT};
use anyhow::{bail, Result};
use serde::{Deserialize, Serialize};
use touchstone_data::io;
use touchstone_data::metrics::ClassificationMetrics;
use touchstone_models::fit;

/// `touchstone ablation`'s options: the training run of every subset, and the hold-out.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, clap::Args)]
pub struct AblationOptions {
    /// The training run of every modality subset.
    #[command(flatten)]
    #[serde(flatten)]
    pub train: TrainOptions,
    /// Hold-out fraction when the dataset has no own test split.
    #[arg(long, default_value_t = DEFAULT_HOLDOUT)]
    pub holdout: f64,
}

impl Default for AblationOptions {
    fn default() -> Self {
        AblationOptions { train: TrainOptions::default(), holdout: DEFAULT_HOLDOUT }
    }
}

/// One model of the ablation: what it was trained on and how it scored.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct AblationRow {
    /// The modalities it saw.
    pub modalities: Vec<String>,
    /// Test accuracy.
    pub accuracy: f64,
    /// The lowest per-class accuracy.
    pub acc_min: f64,
    /// The class of `acc_min`.
    pub acc_min_class: String,
    /// Macro-averaged F1.
    pub macro_f1: f64,
    /// Trainable parameters.
    pub params: usize,
    /// Input channels.
    pub channels: usize,
    /// Its model folder, under the ablation's `out`.
    pub model_dir: String,
}

/// `report.json` of `ablation`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct AblationReport {
    /// The model name.
    pub model: String,
    /// The data spec.
    pub data: String,
    /// The split every model was tested on.
    pub split: String,
    /// The run's seed.
    pub seed: u64,
    /// Each modality alone, then all of them.
    pub ablation: Vec<AblationRow>,
    /// The modality that scored best alone.
    pub leading_modality: String,
}

/// Trains the model on each modality alone and on all of them, on the same hold-out split, and
/// names the leading modality (the best alone). Each model is kept under `OUT/<modalities>/`.
pub fn run(o: &AblationOptions) -> Result<AblationReport> {
    let (a, holdout) = (&o.train, o.holdout);
    crate::protocol::refuse_out_over_input(&a.out, &a.data)?;
    let ds = load_classification(&a.data)?;
    let _lock = crate::protocol::lock_out(&a.out)?;
    let all_names = ds.modality_names();
    if all_names.len() < 2 {
        bail!("ablation: {} declares {} modalities; at least 2 are needed (add ?modalities=name:first-last,...)", a.data, all_names.len());
    }
    let names: Vec<&str> = all_names.iter().map(|m| m.as_str()).collect();
    let mut subsets: Vec<Vec<&str>> = names.iter().map(|&n| vec![n]).collect();
    subsets.push(names.clone());
    // The leading modality is what this finds: degradation augmentation does not apply here.
    let plain = TrainOptions { leading_modality: None, ..a.clone() };
    let mut rows = Vec::new();
    let mut split_name = String::new();
    for sub in &subsets {
        let part = ds.with_modalities(sub)?;
        let mut opts = fit_options(&plain, &part)?;
        opts.train.augment.degrade = 0.0;
        let (tr, te, split) = train_test(&part, holdout, a.seed)?;
        split_name = split.clone();
        let tag = sub.join("+");
        touchstone_data::note!("ablation: {} on {tag} ({} channels), {} train / {} test", a.model, part.n_channels(), tr.len(), te.len());
        let mut model = fit(&tr, &opts, None)?;
        if !part.has_own_split() {
            model.manifest.holdout_fraction = Some(holdout);
        }
        let dir = a.out.join(&tag);
        model.save(&dir)?;
        let mut r = Evaluation::<ClassificationMetrics>::of(&model, &te, &split, a.latency_calls)?;
        r.training = Some(TrainingSummary::of(&model));
        r.write(&dir, &model.manifest.class_names)?;
        touchstone_data::note!("ablation: {tag}: accuracy {:.4}, Acc_min {:.4} ({})", r.scores.accuracy, r.scores.acc_min, r.scores.acc_min_class);
        rows.push(AblationRow {
            modalities: sub.iter().map(|m| m.to_string()).collect(),
            accuracy: r.scores.accuracy,
            acc_min: r.scores.acc_min,
            acc_min_class: r.scores.acc_min_class.clone(),
            macro_f1: r.scores.macro_f1,
            params: r.params,
            channels: part.n_channels(),
            model_dir: tag,
        });
    }
    // At least two single-modality rows (checked above).
    let best = rows[..names.len()].iter().max_by(|x, y| x.accuracy.total_cmp(&y.accuracy)).expect("two or more modalities");
    let leading = best.modalities[0].clone();
    let report =
        AblationReport { model: a.model.clone(), data: a.data.clone(), split: split_name, seed: a.seed, ablation: rows, leading_modality: leading };
    io::write_json_atomic(&a.out.join("report.json"), &report)?;
    let mut md = format!(
        "# Modality ablation: {} on `{}` ({}, seed {})\n\n| trained on | accuracy | Acc_min (class) | macro-F1 | params |\n|---|---|---|---|---|\n",
        a.model, a.data, report.split, a.seed
    );
    for r in &report.ablation {
        md += &format!(
            "| {} | {:.4} | {:.4} ({}) | {:.4} | {} |\n",
            r.modalities.join(" + "),
            r.accuracy,
            r.acc_min,
            r.acc_min_class,
            r.macro_f1,
            r.params
        );
    }
    md += &format!("\nLeading modality (best alone): **{}**.\n", report.leading_modality);
    io::write_atomic(&a.out.join("report.md"), md.as_bytes())?;
    Ok(report)
}
