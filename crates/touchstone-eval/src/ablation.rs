//! `touchstone ablation`: the same model trained on each modality alone and on all of them.

use crate::evaluation::{Evaluation, TrainingSummary};
use crate::protocol::{fit_options, load_classification, train_test, TrainOptions};
use anyhow::{bail, Result};
use serde_json::json;
use touchstone_data::io;
use touchstone_data::metrics::ClassificationMetrics;
use touchstone_models::fit;

/// Trains the model on each modality alone and on all of them, on the same hold-out split, and
/// names the leading modality (the best alone). Each model is kept under `OUT/<modalities>/`.
pub fn ablation(a: &TrainOptions, holdout: f64) -> Result<serde_json::Value> {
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
        rows.push(json!({
            "modalities": sub, "accuracy": r.scores.accuracy, "acc_min": r.scores.acc_min, "acc_min_class": r.scores.acc_min_class,
            "macro_f1": r.scores.macro_f1, "params": r.params, "channels": part.n_channels(), "model_dir": tag,
        }));
    }
    let singles = &rows[..names.len()];
    let best = singles.iter().max_by(|x, y| x["accuracy"].as_f64().unwrap().total_cmp(&y["accuracy"].as_f64().unwrap())).unwrap();
    let leading = best["modalities"][0].as_str().unwrap_or_default().to_string();
    let report = json!({"model": a.model, "data": a.data, "split": split_name, "seed": a.seed, "ablation": rows, "leading_modality": leading});
    io::write_json_atomic(&a.out.join("report.json"), &report)?;
    let mut md = format!("# Modality ablation: {} on `{}` ({split_name}, seed {})\n\n| trained on | accuracy | Acc_min (class) | macro-F1 | params |\n|---|---|---|---|---|\n", a.model, a.data, a.seed);
    for r in &rows {
        let mods: Vec<&str> = r["modalities"].as_array().unwrap().iter().filter_map(|v| v.as_str()).collect();
        md += &format!(
            "| {} | {:.4} | {:.4} ({}) | {:.4} | {} |\n",
            mods.join(" + "),
            r["accuracy"].as_f64().unwrap(),
            r["acc_min"].as_f64().unwrap(),
            r["acc_min_class"].as_str().unwrap_or(""),
            r["macro_f1"].as_f64().unwrap(),
            r["params"]
        );
    }
    md += &format!("\nLeading modality (best alone): **{leading}**.\n");
    io::write_atomic(&a.out.join("report.md"), md.as_bytes())?;
    Ok(report)
}
