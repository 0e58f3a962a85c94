//! `touchstone sim2real`: train on simulated data plus N real samples, test on the rest of the real set.

use crate::evaluation::{Evaluation, RegressionScores, TrainingSummary};
use crate::plot;
use crate::protocol::{fit_options, load_supervised, TrainOptions};
use anyhow::{bail, Result};
use serde::{Deserialize, Serialize};
use touchstone_data::{io, TaskKind};
use touchstone_models::fit;

/// `touchstone sim2real`'s options.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, clap::Args)]
pub struct Sim2RealOptions {
    /// The training run (`data`: the simulated set).
    #[command(flatten)]
    #[serde(flatten)]
    pub train: TrainOptions,
    /// The second ("real") dataset, same channels, real-valued target.
    #[arg(long)]
    pub real: String,
    /// Real samples added to the training set, comma-separated.
    #[arg(long, value_delimiter = ',', default_values_t = Sim2RealOptions::default().n)]
    pub n: Vec<usize>,
}

impl Default for Sim2RealOptions {
    fn default() -> Self {
        Sim2RealOptions { train: TrainOptions::default(), real: String::new(), n: vec![0, 50, 100, 150, 200] }
    }
}

/// One point of the sim-to-real curve: the model trained with `n` real samples.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Sim2RealPoint {
    /// Real samples in training.
    pub n: usize,
    /// Mean absolute error on the real test set, in the target's units.
    pub mae: f64,
    /// Mean absolute percentage error (%).
    pub mape: f64,
    /// Root mean squared error.
    pub rmse: f64,
}

/// `report.json` of `sim2real`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Sim2RealReport {
    /// The model name.
    pub model: String,
    /// The simulated set's spec.
    pub sim: String,
    /// The real set's spec.
    pub real: String,
    /// The run's seed.
    pub seed: u64,
    /// Samples of the simulated set.
    pub sim_samples: usize,
    /// Real samples every model is tested on.
    pub real_test_samples: usize,
    /// One point per N.
    pub curve: Vec<Sim2RealPoint>,
}

/// Sim-to-real (thesis table 5.3): train on the simulated set (`--data`) plus N samples of a
/// second, "real" set, test on the rest of the real set, for each N. The real samples are
/// shuffled once (seed); the first max(N) form the pool the training draws from, the others are
/// the fixed test set, so every N is scored on the same samples.
pub fn run(o: &Sim2RealOptions) -> Result<Sim2RealReport> {
    let (a, real_spec, counts) = (&o.train, o.real.as_str(), o.n.as_slice());
    use rand::seq::SliceRandom;
    use rand::SeedableRng;
    let sim = load_supervised(&a.data)?;
    let real = load_supervised(real_spec)?;
    crate::protocol::refuse_out_over_input(&a.out, &a.data)?;
    crate::protocol::refuse_out_over_input(&a.out, real_spec)?;
    let _lock = crate::protocol::lock_out(&a.out)?;
    if sim.task != TaskKind::Regression || real.task != TaskKind::Regression {
        bail!("sim2real: both sets need a real-valued target ({} is {:?}, {real_spec} is {:?})", a.data, sim.task, real.task);
    }
    if sim.channel_names != real.channel_names {
        bail!("sim2real: the channels differ: {} has {} but {real_spec} has {}", a.data, sim.channel_names.join(","), real.channel_names.join(","));
    }
    let max_n = counts.iter().copied().max().unwrap_or(0);
    if counts.is_empty() || real.len() < max_n + 10 {
        bail!("sim2real: {real_spec} has {} samples; --n up to {max_n} leaves fewer than 10 to test on", real.len());
    }
    let mut order: Vec<usize> = (0..real.len()).collect();
    order.shuffle(&mut rand_chacha::ChaCha8Rng::seed_from_u64(a.seed ^ 0x51_2EA1));
    let test = real.subset(&order[max_n..]);
    let opts = fit_options(a, &sim)?;
    let mut rows = Vec::new();
    let mut curve = Vec::new();
    for &n in counts {
        let mut train = sim.clone();
        train.samples.extend(real.subset(&order[..n]).samples);
        touchstone_data::note!("sim2real: {} on {} simulated + {n} real samples, testing on {} real", a.model, sim.len(), test.len());
        let model = fit(&train, &opts, None)?;
        let dir = a.out.join(format!("n-{n}"));
        model.save(&dir)?;
        let mut r = Evaluation::<RegressionScores>::of(&model, &test, &format!("real, {n} in training"), a.latency_calls)?;
        r.training = Some(TrainingSummary::of(&model));
        r.write(&dir, &[])?;
        touchstone_data::note!("sim2real: N = {n}: MAE {:.4}, MAPE {:.2} %", r.scores.metrics.mae, r.scores.metrics.mape);
        curve.push((n as f64, r.scores.metrics.mae));
        rows.push(Sim2RealPoint { n, mae: r.scores.metrics.mae, mape: r.scores.metrics.mape, rmse: r.scores.metrics.rmse });
    }
    let report = Sim2RealReport {
        model: a.model.clone(),
        sim: a.data.clone(),
        real: real_spec.to_string(),
        seed: a.seed,
        sim_samples: sim.len(),
        real_test_samples: test.len(),
        curve: rows,
    };
    io::write_json_atomic(&a.out.join("report.json"), &report)?;
    let mut md = format!("# Sim-to-real: {} trained on `{}` + N samples of `{real_spec}`\n\nTested on the same {} real samples for every N.\n\n| N | MAE | MAPE % | RMSE |\n|---|---|---|---|\n", a.model, a.data, test.len());
    for r in &report.curve {
        md += &format!("| {} | {:.4} | {:.2} | {:.4} |\n", r.n, r.mae, r.mape, r.rmse);
    }
    md += "\n![MAE against N](curve.png)\n";
    io::write_atomic(&a.out.join("report.md"), md.as_bytes())?;
    plot::line_chart_png(
        &a.out.join("curve.png"),
        &format!("{}: sim-to-real", a.model),
        "real samples in training (N)",
        "MAE on the real test set",
        &[plot::Series { name: a.model.clone(), points: curve }],
        None,
    )?;
    Ok(report)
}
