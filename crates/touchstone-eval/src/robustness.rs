//! How a trained model's accuracy degrades when a sensor gets noisy or dies, or the robot
//! carries more (thesis ch. 6-7): the same test set, degraded at test time on every non-empty
//! subset of modalities (heat maps), swept over noise levels on each modality alone (curves),
//! and biased by a heavier payload; for HAPTR2, how the modality attention weights shift.
//! Every degraded copy draws from an RNG seeded by (seed, scenario, subset, level), so a run is
//! reproducible.

use crate::plot::{heatmap_png, line_chart_png, Cell, Series};
use crate::protocol::{held_out, load_classification};
use rand::SeedableRng;
use serde::{Deserialize, Serialize};
use touchstone_data::degrade::{Degradation, Payload};
use touchstone_data::metrics;
use touchstone_data::Dataset;
use touchstone_models::infer::align_labels;
use touchstone_models::{ModelError, Result, TrainedModel};

/// A degradation code (`N`, `U`, `0`, `RN`, `RU`) at one level (standardised units).
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// The degradation code.
    pub code: String,
    /// Its level (σ or amplitude, in standardised units).
    pub level: f64,
}

impl Scenario {
    /// The thesis's levels: σ 0.7 for Gaussian noise, a 0.5 for uniform noise (added or
    /// replacing the signal).
    pub fn default_level(code: &str) -> f64 {
        match code {
            "N" | "RN" => 0.7,
            "U" | "RU" => 0.5,
            _ => 0.0,
        }
    }

    /// `CODE[:LEVEL]`, comma-separated: `N,U,0,RN,RU` or `N:1.0,0`.
    pub fn parse_list(spec: &str) -> Result<Vec<Scenario>> {
        let mut out = Vec::new();
        for item in spec.split(',').map(str::trim).filter(|s| !s.is_empty()) {
            let (code, level) = match item.split_once(':') {
                Some((c, l)) => {
                    let level: f64 = l.parse().map_err(|_| ModelError::Invalid(format!("--scenarios `{item}`: level `{l}` is not a number")))?;
                    (c, level)
                }
                None => (item, Scenario::default_level(item)),
            };
            if !level.is_finite() || level < 0.0 {
                return Err(ModelError::Invalid(format!("--scenarios `{item}`: the level must be a finite number ≥ 0")));
            }
            Degradation::parse(code, level)?;
            out.push(Scenario { code: code.to_string(), level });
        }
        if out.is_empty() {
            return Err(ModelError::Invalid("--scenarios: expected at least one of N, U, 0, RN, RU".into()));
        }
        Ok(out)
    }

    /// The degradation this scenario applies.
    pub fn degradation(&self) -> Degradation {
        Degradation::parse(&self.code, self.level).expect("validated when parsed")
    }

    /// `N σ=0.7`, `0`.
    pub fn label(&self) -> String {
        match self.code.as_str() {
            "0" => "0 (dead)".into(),
            "N" | "RN" => format!("{} σ={}", self.code, self.level),
            _ => format!("{} a={}", self.code, self.level),
        }
    }
}

/// `KIND:FROM:TO:STEPS`, e.g. `uniform:0:0.25:11`, or `KIND:L1,L2,...`; KIND is `uniform`/`U`, `gaussian`/`N`,
/// `replace-uniform`/`RU` or `replace-gaussian`/`RN`.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepSpec {
    /// The degradation code of the sweep.
    pub code: String,
    /// The levels, in order.
    pub levels: Vec<f64>,
}

/// `steps` evenly spaced values from `from` to `to`, both included.
pub fn linspace(from: f64, to: f64, steps: usize) -> Vec<f64> {
    if steps == 1 {
        return vec![from];
    }
    (0..steps).map(|i| from + (to - from) * i as f64 / (steps - 1) as f64).collect()
}

/// `FROM:TO:STEPS` → the levels (STEPS ≥ 1, finite bounds).
pub fn parse_range(flag: &str, spec: &str) -> Result<Vec<f64>> {
    let parts: Vec<&str> = spec.split(':').collect();
    let bad = || ModelError::Invalid(format!("{flag} `{spec}`: expected FROM:TO:STEPS, e.g. 0:0.25:11"));
    if parts.len() != 3 {
        return Err(bad());
    }
    let from: f64 = parts[0].trim().parse().map_err(|_| bad())?;
    let to: f64 = parts[1].trim().parse().map_err(|_| bad())?;
    let steps: usize = parts[2].trim().parse().map_err(|_| bad())?;
    if !from.is_finite() || !to.is_finite() || steps == 0 || steps > 1000 {
        return Err(bad());
    }
    Ok(linspace(from, to, steps))
}

impl SweepSpec {
    /// Parses `KIND:FROM:TO:STEPS` or `KIND:L1,L2,...`; an error names what is wrong.
    pub fn parse(spec: &str) -> Result<SweepSpec> {
        let (kind, range) = spec
            .split_once(':')
            .ok_or_else(|| ModelError::Invalid(format!("--sweep `{spec}`: expected KIND:FROM:TO:STEPS, e.g. uniform:0:0.25:11")))?;
        let code = match kind {
            "uniform" | "U" => "U",
            "gaussian" | "N" => "N",
            "replace-uniform" | "RU" => "RU",
            "replace-gaussian" | "RN" => "RN",
            other => {
                return Err(ModelError::Invalid(format!(
                    "--sweep `{spec}`: unknown kind `{other}`: expected uniform, gaussian, replace-uniform or replace-gaussian"
                )))
            }
        };
        // FROM:TO:STEPS, or an explicit list L1,L2,... of levels.
        let levels = if range.contains(',') || !range.contains(':') {
            range
                .split(',')
                .map(|l| l.trim().parse::<f64>().ok().filter(|v| v.is_finite()))
                .collect::<Option<Vec<f64>>>()
                .ok_or_else(|| ModelError::Invalid(format!("--sweep `{spec}`: expected KIND:FROM:TO:STEPS or KIND:L1,L2,... with numbers")))?
        } else {
            parse_range("--sweep", range)?
        };
        if levels.iter().any(|&l| l < 0.0) {
            return Err(ModelError::Invalid(format!("--sweep `{spec}`: noise levels must be ≥ 0")));
        }
        Ok(SweepSpec { code: code.into(), levels })
    }

    fn kind_name(&self) -> &'static str {
        match self.code.as_str() {
            "U" => "uniform",
            "N" => "gaussian",
            "RU" => "replace-uniform",
            _ => "replace-gaussian",
        }
    }
}

/// Accuracy under one degradation of one modality subset.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ScenarioResult {
    /// The degradation code.
    pub scenario: String,
    /// The degraded modalities.
    pub modalities: Vec<String>,
    /// The level.
    pub level: f64,
    /// Accuracy under it.
    pub accuracy: f64,
    /// Acc_min under it.
    pub acc_min: f64,
    /// HAPTR2: the mean modality weight (over samples and time steps), one per modality.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub modality_weights: Option<Vec<f64>>,
}

/// One point of an accuracy curve.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CurvePoint {
    /// The level (noise, or extra payload).
    pub level: f64,
    /// Accuracy at it.
    pub accuracy: f64,
}

/// Accuracy against the noise level, for one modality subset.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SweepCurve {
    /// The sweep's kind (`uniform`, `gaussian`, …).
    pub kind: String,
    /// Its degradation code.
    pub scenario: String,
    /// The degraded modalities.
    pub modalities: Vec<String>,
    /// The curve.
    pub points: Vec<CurvePoint>,
}

/// Accuracy against the extra payload (0 = original mass, 2 = three times).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PayloadCurve {
    /// The force channels the payload loads.
    pub force_channels: Vec<String>,
    /// Leg angle from the ground normal over the stance (from, to), degrees.
    pub swing_deg: [f64; 2],
    /// Nominal load (norm of the training-set mean force), raw units.
    pub nominal_load: f64,
    /// The curve.
    pub points: Vec<CurvePoint>,
}

/// HAPTR2's modality attention on the clean test set.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ModalityWeights {
    /// The modalities, in weight order.
    pub modalities: Vec<String>,
    /// Class names, in `per_class` order.
    pub class_names: Vec<String>,
    /// `[class][modality]`: mean weight over the class's samples and their time steps.
    pub per_class: Vec<Vec<f64>>,
    /// `[step][modality]`: mean weight over samples at each time step.
    pub per_step: Vec<Vec<f64>>,
    /// Mean weight over everything, one per modality.
    pub mean: Vec<f64>,
}

/// `robustness`'s `report.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RobustnessReport {
    /// The model folder.
    pub model: String,
    /// The data spec.
    pub data: String,
    /// The part degraded: `test`, `train` or `all`.
    pub split: String,
    /// Samples degraded.
    pub n_samples: usize,
    /// Seeds the noise.
    pub seed: u64,
    /// The model's modalities.
    pub modalities: Vec<String>,
    /// Accuracy on the clean data.
    pub clean_accuracy: f64,
    /// Acc_min on the clean data.
    pub clean_acc_min: f64,
    /// Every scenario on every non-empty modality subset.
    pub scenarios: Vec<ScenarioResult>,
    /// The noise sweeps.
    pub sweeps: Vec<SweepCurve>,
    /// The payload curve (when asked for).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub payload: Option<PayloadCurve>,
    /// HAPTR2's modality attention on the clean data.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub modality_weights: Option<ModalityWeights>,
}

/// What to run.
#[derive(Debug, Clone)]
pub struct RobustnessPlan {
    /// Degradations, each on every modality subset.
    pub scenarios: Vec<Scenario>,
    /// Noise sweeps.
    pub sweeps: Vec<SweepSpec>,
    /// Payload levels with the sensor geometry.
    pub payload: Option<(Vec<f64>, Payload)>,
    /// Seeds the noise.
    pub seed: u64,
}

/// The model's modalities as (name, channels); a model without declared modalities has one,
/// `all`, made of every channel. A stream's channels are numbered after the signal's (stream 0
/// from `C`, stream 1 after it, …), so one index list names any mix of them (see [`degrade`]).
pub fn modality_groups(model: &TrainedModel) -> Vec<(String, Vec<usize>)> {
    let m = &model.manifest;
    let mut groups: Vec<(String, Vec<usize>)> = if m.modalities.is_empty() {
        if m.channel_names.is_empty() {
            Vec::new()
        } else {
            vec![("all".into(), (0..m.channel_names.len()).collect())]
        }
    } else {
        m.modalities.iter().map(|md| (md.name.clone(), md.channels.clone())).collect()
    };
    let mut next = m.channel_names.len();
    for s in &m.streams {
        let n = s.stream.channel_names.len();
        groups.push((s.stream.name.clone(), (next..next + n).collect()));
        next += n;
    }
    groups
}

/// Every channel the model reads, the streams' included (numbered as in [`modality_groups`]).
fn all_channels(model: &TrainedModel) -> Vec<usize> {
    let m = &model.manifest;
    (0..m.channel_names.len() + m.streams.iter().map(|s| s.stream.channel_names.len()).sum::<usize>()).collect()
}

/// A degraded copy of `ds`: `channels` (numbered as in [`modality_groups`]) of the signal and of
/// the streams, each in its own standardised units.
pub fn degrade(model: &TrainedModel, d: Degradation, ds: &Dataset, channels: &[usize], seed: u64) -> Result<Dataset> {
    let m = &model.manifest;
    let c = m.channel_names.len();
    let own: Vec<usize> = channels.iter().copied().filter(|&ch| ch < c).collect();
    let mut out = if own.is_empty() { ds.clone() } else { d.apply_dataset(ds, &own, &m.standardizer, seed)? };
    let mut first = c;
    for (si, st) in m.streams.iter().enumerate() {
        let n = st.stream.channel_names.len();
        let picked: Vec<usize> = channels.iter().filter(|&&ch| ch >= first && ch < first + n).map(|&ch| ch - first).collect();
        if !picked.is_empty() {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ (si as u64 + 1).wrapping_mul(0xD1B5_4A32_D192_ED03));
            for s in &mut out.samples {
                let x = s.streams.get_mut(si).ok_or_else(|| ModelError::Mismatch(format!("a sample has no `{}` stream", st.stream.name)))?;
                d.apply(x, &picked, &st.standardizer, &mut rng);
            }
        }
        first += n;
    }
    Ok(out)
}

/// Every non-empty subset of the modalities, smallest first (singles, pairs, …, all), as
/// (names, channels). Beyond 10 modalities the 1023 subsets are too many to chart: an error.
pub fn modality_subsets(groups: &[(String, Vec<usize>)]) -> Result<Vec<(Vec<String>, Vec<usize>)>> {
    let m = groups.len();
    if m > 10 {
        return Err(ModelError::Invalid(format!("{m} modalities: too many for every subset (at most 10)")));
    }
    let mut masks: Vec<u32> = (1..(1u32 << m)).collect();
    masks.sort_by_key(|&k| (k.count_ones(), k));
    Ok(masks
        .into_iter()
        .map(|k| {
            let picked: Vec<&(String, Vec<usize>)> = (0..m).filter(|i| k >> i & 1 == 1).map(|i| &groups[i]).collect();
            let mut ch: Vec<usize> = picked.iter().flat_map(|g| g.1.iter().copied()).collect();
            ch.sort_unstable();
            (picked.iter().map(|g| g.0.clone()).collect(), ch)
        })
        .collect())
}

/// One evaluation: accuracy, Acc_min and, for HAPTR2, the weights of every sample `[T][M]`.
struct Outcome {
    metrics: metrics::ClassificationMetrics,
    weights: Option<Vec<Vec<Vec<f32>>>>,
}

fn score(model: &TrainedModel, ds: &Dataset, truth: &[usize]) -> Result<Outcome> {
    let preds = model.predict_samples(&ds.samples)?;
    let classes: Vec<usize> = preds.iter().map(|p| p.class_index).collect();
    let weights = preds.iter().map(|p| p.modality_weights.clone()).collect::<Option<Vec<_>>>();
    // Only the real (unpadded) steps of each sample count towards its weights.
    let weights = weights.map(|w| w.into_iter().zip(&ds.samples).map(|(w, s)| w.into_iter().take(s.signal.len().max(1)).collect()).collect());
    Ok(Outcome { metrics: metrics::classification(truth, &classes, &model.manifest.class_names), weights })
}

fn mean_weights(w: &[Vec<Vec<f32>>]) -> Vec<f64> {
    let m = w.iter().flat_map(|s| s.first()).map(|r| r.len()).next().unwrap_or(0);
    let mut sum = vec![0f64; m];
    let mut n = 0usize;
    for row in w.iter().flatten() {
        for (a, &v) in sum.iter_mut().zip(row) {
            *a += v as f64;
        }
        n += 1;
    }
    sum.iter().map(|s| s / n.max(1) as f64).collect()
}

/// Per-class and per-step means of the clean weights.
fn weight_summary(w: &[Vec<Vec<f32>>], truth: &[usize], class_names: &[String], names: Vec<String>) -> ModalityWeights {
    let n_classes = class_names.len();
    let m = names.len();
    let mut per_class = vec![vec![0f64; m]; n_classes];
    let mut class_n = vec![0usize; n_classes];
    let steps = w.iter().map(|s| s.len()).max().unwrap_or(0);
    let mut per_step = vec![vec![0f64; m]; steps];
    let mut step_n = vec![0usize; steps];
    for (sample, &c) in w.iter().zip(truth) {
        for (t, row) in sample.iter().enumerate() {
            for k in 0..m.min(row.len()) {
                per_class[c][k] += row[k] as f64;
                per_step[t][k] += row[k] as f64;
            }
            class_n[c] += 1;
            step_n[t] += 1;
        }
    }
    for (row, &n) in per_class.iter_mut().zip(&class_n) {
        row.iter_mut().for_each(|v| *v /= n.max(1) as f64);
    }
    for (row, &n) in per_step.iter_mut().zip(&step_n) {
        row.iter_mut().for_each(|v| *v /= n.max(1) as f64);
    }
    ModalityWeights { modalities: names, class_names: class_names.to_vec(), per_class, per_step, mean: mean_weights(w) }
}

/// The RNG seed of one degraded copy.
fn seed_of(seed: u64, scenario: usize, subset: usize, level: usize) -> u64 {
    seed ^ ((scenario as u64) << 48 | (subset as u64) << 24 | level as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
}

/// Runs `plan` on `ds` (the held-out data, raw units); `progress` hears each finished step.
pub fn evaluate(model: &TrainedModel, ds: &Dataset, plan: &RobustnessPlan, mut progress: impl FnMut(&str)) -> Result<RobustnessReport> {
    model.check_compatible(ds)?;
    let truth = align_labels(ds, &model.manifest.class_names)?;
    let groups = modality_groups(model);
    let names: Vec<String> = groups.iter().map(|g| g.0.clone()).collect();
    let clean = score(model, ds, &truth)?;
    progress(&format!("clean: accuracy {:.4}", clean.metrics.accuracy));
    let modality_weights = clean.weights.as_ref().map(|w| weight_summary(w, &truth, &model.manifest.class_names, names.clone()));

    let subsets = modality_subsets(&groups)?;
    let mut scenarios = Vec::new();
    for (si, sc) in plan.scenarios.iter().enumerate() {
        for (bi, (mods, ch)) in subsets.iter().enumerate() {
            let degraded = degrade(model, sc.degradation(), ds, ch, seed_of(plan.seed, si, bi, 0))?;
            let o = score(model, &degraded, &truth)?;
            progress(&format!("{} on {}: accuracy {:.4}", sc.label(), mods.join("+"), o.metrics.accuracy));
            scenarios.push(ScenarioResult {
                scenario: sc.code.clone(),
                modalities: mods.clone(),
                level: sc.level,
                accuracy: o.metrics.accuracy,
                acc_min: o.metrics.acc_min,
                modality_weights: o.weights.as_deref().map(mean_weights),
            });
        }
    }

    // Sweeps: each modality alone, and all of them together when there are several.
    let mut targets: Vec<(Vec<String>, Vec<usize>)> = groups.iter().map(|(n, c)| (vec![n.clone()], c.clone())).collect();
    if groups.len() > 1 {
        targets.push((names.clone(), all_channels(model)));
    }
    let mut sweeps = Vec::new();
    for (wi, sw) in plan.sweeps.iter().enumerate() {
        for (ti, (mods, ch)) in targets.iter().enumerate() {
            let mut points = Vec::new();
            for (li, &level) in sw.levels.iter().enumerate() {
                let d = Degradation::parse(&sw.code, level)?;
                // Adding zero noise is the clean set; replacing by zero-width noise is not.
                let accuracy = if level == 0.0 && matches!(d, Degradation::Gaussian(_) | Degradation::Uniform(_)) {
                    clean.metrics.accuracy
                } else {
                    let degraded = degrade(model, d, ds, ch, seed_of(plan.seed ^ 0x5eed, wi, ti, li))?;
                    score(model, &degraded, &truth)?.metrics.accuracy
                };
                points.push(CurvePoint { level, accuracy });
            }
            progress(&format!(
                "{} sweep on {}: {:.4} → {:.4}",
                sw.kind_name(),
                mods.join("+"),
                points[0].accuracy,
                points.last().map(|p| p.accuracy).unwrap_or(f64::NAN)
            ));
            sweeps.push(SweepCurve { kind: sw.kind_name().into(), scenario: sw.code.clone(), modalities: mods.clone(), points });
        }
    }

    let payload = match &plan.payload {
        None => None,
        Some((levels, p)) => {
            let mut points = Vec::new();
            for &extra in levels {
                let accuracy =
                    if extra == 0.0 { clean.metrics.accuracy } else { score(model, &p.apply_dataset(ds, extra)?, &truth)?.metrics.accuracy };
                points.push(CurvePoint { level: extra, accuracy });
            }
            progress(&format!("payload sweep: {:.4} → {:.4}", points[0].accuracy, points.last().map(|p| p.accuracy).unwrap_or(f64::NAN)));
            Some(PayloadCurve {
                force_channels: p.force.iter().map(|&c| model.manifest.channel_names[c].clone()).collect(),
                swing_deg: [p.swing_deg.0, p.swing_deg.1],
                nominal_load: p.weight,
                points,
            })
        }
    };

    Ok(RobustnessReport {
        model: model.manifest.model.clone(),
        data: String::new(),
        split: String::new(),
        n_samples: ds.len(),
        seed: plan.seed,
        modalities: names,
        clean_accuracy: clean.metrics.accuracy,
        clean_acc_min: clean.metrics.acc_min,
        scenarios,
        sweeps,
        payload,
        modality_weights,
    })
}

/// Distinct scenario rows `(code, level)` in report order.
fn scenario_rows(r: &RobustnessReport) -> Vec<(String, f64)> {
    let mut rows: Vec<(String, f64)> = Vec::new();
    for s in &r.scenarios {
        if !rows.iter().any(|(c, l)| *c == s.scenario && *l == s.level) {
            rows.push((s.scenario.clone(), s.level));
        }
    }
    rows
}

fn subset_columns(r: &RobustnessReport) -> Vec<Vec<String>> {
    let mut cols: Vec<Vec<String>> = Vec::new();
    for s in &r.scenarios {
        if !cols.contains(&s.modalities) {
            cols.push(s.modalities.clone());
        }
    }
    cols
}

fn find<'a>(r: &'a RobustnessReport, code: &str, level: f64, mods: &[String]) -> Option<&'a ScenarioResult> {
    r.scenarios.iter().find(|s| s.scenario == code && s.level == level && s.modalities == mods)
}

/// Writes `report.json`, `report.md` and the PNGs (heat map, sweep curves, payload curve,
/// modality weights) into `dir`.
pub fn write(dir: &std::path::Path, r: &RobustnessReport) -> Result<()> {
    use touchstone_data::io;
    std::fs::create_dir_all(dir).map_err(|e| touchstone_data::DataError::io(dir, e))?;
    let rows = scenario_rows(r);
    let cols = subset_columns(r);
    let row_labels: Vec<String> = rows.iter().map(|(c, l)| Scenario { code: c.clone(), level: *l }.label()).collect();
    let col_labels: Vec<String> = cols.iter().map(|c| c.join("+")).collect();
    if !rows.is_empty() {
        let cells: Vec<Vec<Cell>> = rows
            .iter()
            .map(|(code, level)| {
                cols.iter()
                    .map(|mods| match find(r, code, *level, mods) {
                        Some(s) => Cell { shade: s.accuracy, text: vec![format!("{:.1}%", 100.0 * s.accuracy)] },
                        None => Cell { shade: 0.0, text: vec![] },
                    })
                    .collect()
            })
            .collect();
        heatmap_png(
            &dir.join("heatmap.png"),
            &format!("{}: test accuracy under degradation (clean {:.1}%)", r.model, 100.0 * r.clean_accuracy),
            &row_labels,
            &col_labels,
            &cells,
            "rows: degradation, columns: degraded modalities",
        )?;
    }
    let mut kinds: Vec<&str> = r.sweeps.iter().map(|s| s.kind.as_str()).collect();
    kinds.dedup();
    for kind in &kinds {
        let series: Vec<Series> = r
            .sweeps
            .iter()
            .filter(|s| s.kind == *kind)
            .map(|s| Series {
                name: format!("noise on {}", s.modalities.join("+")),
                points: s.points.iter().map(|p| (p.level, p.accuracy)).collect(),
            })
            .collect();
        let x = if kind.contains("gaussian") { "noise SD (standardised units)" } else { "noise half-range a (standardised units)" };
        line_chart_png(&dir.join(format!("sweep-{kind}.png")), &format!("{}: {kind} noise", r.model), x, "test accuracy", &series, Some((0.0, 1.0)))?;
    }
    if let Some(p) = &r.payload {
        let series =
            [Series { name: format!("bias on {}", p.force_channels.join(",")), points: p.points.iter().map(|q| (q.level, q.accuracy)).collect() }];
        line_chart_png(
            &dir.join("payload.png"),
            &format!("{}: payload change", r.model),
            "extra mass (× original)",
            "test accuracy",
            &series,
            Some((0.0, 1.0)),
        )?;
    }
    if let Some(w) = &r.modality_weights {
        let series: Vec<Series> = w
            .modalities
            .iter()
            .enumerate()
            .map(|(k, name)| Series { name: name.clone(), points: w.per_step.iter().enumerate().map(|(t, row)| (t as f64, row[k])).collect() })
            .collect();
        line_chart_png(
            &dir.join("weights-per-step.png"),
            &format!("{}: mean modality weight per time step (clean)", r.model),
            "time step",
            "weight",
            &series,
            Some((0.0, 1.0)),
        )?;
        let class_cells: Vec<Vec<Cell>> =
            w.per_class.iter().map(|row| row.iter().map(|&v| Cell { shade: v, text: vec![format!("{v:.2}")] }).collect()).collect();
        heatmap_png(
            &dir.join("weights-per-class.png"),
            &format!("{}: mean modality weight per true class (clean)", r.model),
            &w.class_names,
            &w.modalities,
            &class_cells,
            "rows: true class, columns: modality",
        )?;
        // Rows: clean, then each scenario on each single modality; columns: modalities.
        let mut labels = vec!["clean".to_string()];
        let mut cells = vec![w.mean.iter().map(|&v| Cell { shade: v, text: vec![format!("{v:.2}")] }).collect::<Vec<_>>()];
        for s in r.scenarios.iter().filter(|s| s.modalities.len() == 1) {
            if let Some(mw) = &s.modality_weights {
                labels.push(format!("{} on {}", Scenario { code: s.scenario.clone(), level: s.level }.label(), s.modalities[0]));
                cells.push(mw.iter().map(|&v| Cell { shade: v, text: vec![format!("{v:.2}")] }).collect());
            }
        }
        heatmap_png(
            &dir.join("weights-shift.png"),
            &format!("{}: mean modality weight", r.model),
            &labels,
            &w.modalities,
            &cells,
            "rows: test condition, columns: modality",
        )?;
    }
    io::write_json_atomic(&dir.join("report.json"), r)?;
    io::write_atomic(&dir.join("report.md"), markdown(r).as_bytes())?;
    Ok(())
}

/// The report as Markdown (`report.md`).
pub fn markdown(r: &RobustnessReport) -> String {
    let mut s = format!(
        "# Robustness of {} on `{}` ({}, {} samples, seed {})\n\nClean accuracy **{:.2} %** (Acc_min {:.2} %).\n\n",
        r.model,
        r.data,
        r.split,
        r.n_samples,
        r.seed,
        100.0 * r.clean_accuracy,
        100.0 * r.clean_acc_min
    );
    let cols = subset_columns(r);
    if !cols.is_empty() {
        s += "## Accuracy (%) per degradation and degraded modalities\n\n| degradation | ";
        s += &cols.iter().map(|c| c.join("+")).collect::<Vec<_>>().join(" | ");
        s += &format!(" |\n|---|{}\n", "---|".repeat(cols.len()));
        for (code, level) in scenario_rows(r) {
            let cells: Vec<String> =
                cols.iter().map(|m| find(r, &code, level, m).map(|x| format!("{:.2}", 100.0 * x.accuracy)).unwrap_or_default()).collect();
            s += &format!("| {} | {} |\n", Scenario { code, level }.label(), cells.join(" | "));
        }
        s += "\n![heat map](heatmap.png)\n\n";
    }
    let mut kinds: Vec<&str> = r.sweeps.iter().map(|c| c.kind.as_str()).collect();
    kinds.dedup();
    for kind in kinds {
        let curves: Vec<&SweepCurve> = r.sweeps.iter().filter(|c| c.kind == kind).collect();
        s += &format!("## {kind} noise sweep: accuracy (%)\n\n| level | ");
        s += &curves.iter().map(|c| format!("on {}", c.modalities.join("+"))).collect::<Vec<_>>().join(" | ");
        s += &format!(" |\n|---|{}\n", "---|".repeat(curves.len()));
        for (i, p) in curves[0].points.iter().enumerate() {
            let cells: Vec<String> = curves.iter().map(|c| format!("{:.2}", 100.0 * c.points[i].accuracy)).collect();
            s += &format!("| {:.4} | {} |\n", p.level, cells.join(" | "));
        }
        s += &format!("\n![{kind} sweep](sweep-{kind}.png)\n\n");
    }
    if let Some(p) = &r.payload {
        s += &format!(
            "## Payload change (bias on {} along gravity, leg {}° → {}° from the normal, nominal load {:.3})\n\n| extra mass | accuracy (%) |\n|---|---|\n",
            p.force_channels.join(", "),
            p.swing_deg[0],
            p.swing_deg[1],
            p.nominal_load
        );
        for q in &p.points {
            s += &format!("| {:.2} | {:.2} |\n", q.level, 100.0 * q.accuracy);
        }
        s += "\n![payload](payload.png)\n\n";
    }
    if let Some(w) = &r.modality_weights {
        s += &format!("## Modality attention weights (clean)\n\nMean: {}\n\n![per step](weights-per-step.png) ![per class](weights-per-class.png) ![shift](weights-shift.png)\n\n", 
            w.modalities.iter().zip(&w.mean).map(|(n, v)| format!("{n} {v:.3}")).collect::<Vec<_>>().join(", "));
    }
    s
}

// ---- The demo's Gaussian-noise sweep, as one flat list of points ----

/// One point of the demo's noise sweep.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SweepPoint {
    /// The degraded modality (`all` for every channel).
    pub modality: String,
    /// The noise level (σ, standardised units).
    pub level: f64,
    /// Accuracy at it.
    pub accuracy: f64,
}

/// Accuracy on `ds` with Gaussian noise N(0, σ) (standardised units) added to each modality
/// alone and to all channels, for every σ in `levels`. Deterministic for a given `seed`.
pub fn gaussian_noise_sweep(model: &TrainedModel, ds: &Dataset, levels: &[f64], seed: u64) -> Result<Vec<SweepPoint>> {
    let plan = RobustnessPlan { scenarios: vec![], sweeps: vec![SweepSpec { code: "N".into(), levels: levels.to_vec() }], payload: None, seed };
    let r = evaluate(model, ds, &plan, |_| {})?;
    Ok(r.sweeps
        .iter()
        .flat_map(|c| {
            let name = if c.modalities.len() > 1 { "all".to_string() } else { c.modalities[0].clone() };
            c.points.iter().map(move |p| SweepPoint { modality: name.clone(), level: p.level, accuracy: p.accuracy })
        })
        .collect())
}

fn point_names(points: &[SweepPoint]) -> Vec<&str> {
    let mut names: Vec<&str> = Vec::new();
    for p in points {
        if !names.contains(&p.modality.as_str()) {
            names.push(&p.modality);
        }
    }
    names
}

/// Accuracy-vs-noise plot, one line per degraded modality.
pub fn sweep_png(path: &std::path::Path, points: &[SweepPoint], title: &str) -> Result<()> {
    let series: Vec<Series> = point_names(points)
        .iter()
        .map(|n| Series {
            name: format!("noise on {n}"),
            points: points.iter().filter(|p| p.modality == *n).map(|p| (p.level, p.accuracy)).collect(),
        })
        .collect();
    line_chart_png(path, title, "Gaussian noise SD (standardised units)", "test accuracy", &series, Some((0.0, 1.0)))?;
    Ok(())
}

/// A Markdown table: one row per level, one column per modality.
pub fn sweep_markdown(points: &[SweepPoint]) -> String {
    let names = point_names(points);
    let mut levels: Vec<f64> = Vec::new();
    for p in points {
        if !levels.contains(&p.level) {
            levels.push(p.level);
        }
    }
    let mut s = format!(
        "| noise SD | {} |\n|---|{}\n",
        names.iter().map(|n| format!("noise on {n}")).collect::<Vec<_>>().join(" | "),
        "---|".repeat(names.len())
    );
    for l in levels {
        let cells: Vec<String> = names
            .iter()
            .map(|n| points.iter().find(|p| p.modality == *n && p.level == l).map(|p| format!("{:.4}", p.accuracy)).unwrap_or_default())
            .collect();
        s += &format!("| {l} | {} |\n", cells.join(" | "));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_scenarios_sweeps_and_ranges_with_clear_errors() {
        let s = Scenario::parse_list("N,U,0,RN:1.5,RU").unwrap();
        assert_eq!(
            s.iter().map(|x| (x.code.as_str(), x.level)).collect::<Vec<_>>(),
            vec![("N", 0.7), ("U", 0.5), ("0", 0.0), ("RN", 1.5), ("RU", 0.5)]
        );
        assert!(Scenario::parse_list("N,X").unwrap_err().to_string().contains("unknown degradation `X`"));
        assert!(Scenario::parse_list("N:abc").unwrap_err().to_string().contains("not a number"));
        assert!(Scenario::parse_list("").is_err());
        let w = SweepSpec::parse("uniform:0:0.25:11").unwrap();
        assert_eq!(w.code, "U");
        assert_eq!(w.levels.len(), 11);
        assert!((w.levels[10] - 0.25).abs() < 1e-12 && (w.levels[1] - 0.025).abs() < 1e-12);
        assert!(SweepSpec::parse("pink:0:1:3").unwrap_err().to_string().contains("unknown kind `pink`"));
        assert!(SweepSpec::parse("uniform:0:1").unwrap_err().to_string().contains("FROM:TO:STEPS"));
        assert!(SweepSpec::parse("gaussian:-1:1:3").is_err());
        assert_eq!(SweepSpec::parse("RN:0.5,1,2").unwrap(), SweepSpec { code: "RN".into(), levels: vec![0.5, 1.0, 2.0] });
        assert!(SweepSpec::parse("N:0.5,x").is_err());
        assert_eq!(parse_range("--payload", "0:2:11").unwrap()[5], 1.0);
        assert!(parse_range("--payload", "0:nan:3").is_err());
    }

    #[test]
    fn subsets_cover_every_non_empty_combination_smallest_first() {
        let g = vec![("force".to_string(), vec![0, 1, 2]), ("torque".to_string(), vec![3, 4, 5]), ("imu".to_string(), vec![6])];
        let s = modality_subsets(&g).unwrap();
        assert_eq!(s.len(), 7);
        assert_eq!(s[0].0, vec!["force"]);
        assert_eq!(s[3].0, vec!["force", "torque"]);
        assert_eq!(s[6].1, vec![0, 1, 2, 3, 4, 5, 6]);
        let names: std::collections::BTreeSet<Vec<String>> = s.iter().map(|x| x.0.clone()).collect();
        assert_eq!(names.len(), 7, "no subset twice");
    }
}

// ---- The `robustness` experiment ----

/// What `robustness` degrades and how (the CLI's flags).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, clap::Args)]
pub struct RobustnessOptions {
    /// The trained model's folder.
    #[arg(long)]
    pub model: std::path::PathBuf,
    /// Data spec FORMAT:PATH[?key=value&...]
    #[arg(long)]
    pub data: String,
    /// Which part of DATA to degrade: test (the model's held-out set), train or all.
    #[arg(long, default_value_t = RobustnessOptions::default().split)]
    pub split: String,
    /// Degradations, each CODE or CODE:LEVEL (N σ 0.7, U a 0.5, 0, RN σ 0.7, RU a 0.5), each applied to every non-empty subset of modalities.
    #[arg(long, default_value_t = RobustnessOptions::default().scenarios)]
    pub scenarios: String,
    /// Noise sweep KIND:FROM:TO:STEPS or KIND:L1,L2,... (uniform, gaussian, replace-uniform, replace-gaussian) on each modality alone and on all (repeatable).
    #[arg(long = "sweep", default_values_t = RobustnessOptions::default().sweeps)]
    pub sweeps: Vec<String>,
    /// Payload sweep FROM:TO:STEPS of extra mass (0 = original, 2 = three times), e.g. 0:2:11.
    #[arg(long)]
    pub payload: Option<String>,
    /// Force channels x,y,z (names or indices) for --payload (default: the `force` modality).
    #[arg(long)]
    pub force_channels: Option<String>,
    /// Leg angle from the ground normal over the stance, FROM:TO degrees.
    #[arg(long, default_value_t = RobustnessOptions::default().swing)]
    pub swing: String,
    /// The seed of every degraded copy.
    #[arg(long, default_value_t = RobustnessOptions::default().seed)]
    pub seed: u64,
    /// Output folder.
    #[arg(long)]
    pub out: std::path::PathBuf,
}

impl Default for RobustnessOptions {
    fn default() -> Self {
        RobustnessOptions {
            model: Default::default(),
            data: String::new(),
            split: "test".into(),
            scenarios: "N,U,0,RN,RU".into(),
            sweeps: vec!["uniform:0:0.25:11".into()],
            payload: None,
            force_channels: None,
            swing: "60:15".into(),
            seed: 42,
            out: Default::default(),
        }
    }
}

/// The three force channels: named (or numbered) by `--force-channels`, else the model's
/// `force` modality.
fn force_channels(model: &TrainedModel, flag: Option<&str>) -> anyhow::Result<[usize; 3]> {
    let names = &model.manifest.channel_names;
    let picked: Vec<usize> = match flag {
        Some(list) => list
            .split(',')
            .map(str::trim)
            .map(|c| match names.iter().position(|n| n == c) {
                Some(i) => Ok(i),
                None => c.parse::<usize>().ok().filter(|&i| i < names.len()).ok_or_else(|| {
                    anyhow::anyhow!(
                        "--force-channels: `{c}` is neither a channel of the model ({}) nor an index below {}",
                        names.join(","),
                        names.len()
                    )
                }),
            })
            .collect::<anyhow::Result<_>>()?,
        None => match model.manifest.modalities.iter().find(|m| m.name == "force") {
            Some(m) => m.channels.clone(),
            None => anyhow::bail!("--payload needs the force channels: the model declares no `force` modality; pass --force-channels X,Y,Z"),
        },
    };
    match picked.as_slice() {
        &[x, y, z] => Ok([x, y, z]),
        other => anyhow::bail!("--payload: expected 3 force channels (x, y, z), got {}", other.len()),
    }
}

fn parse_swing(s: &str) -> anyhow::Result<(f64, f64)> {
    let bad = || anyhow::anyhow!("--swing `{s}`: expected FROM:TO in degrees, e.g. 60:15");
    let (a, b) = s.split_once(':').ok_or_else(bad)?;
    let (a, b): (f64, f64) = (a.trim().parse().map_err(|_| bad())?, b.trim().parse().map_err(|_| bad())?);
    if !(a.is_finite() && b.is_finite()) {
        return Err(bad());
    }
    Ok((a, b))
}

/// `robustness`: degrades the model's held-out data and writes the report into `a.out`.
pub fn run(a: &RobustnessOptions) -> anyhow::Result<RobustnessReport> {
    let model = TrainedModel::load(&a.model)?;
    if model.manifest.features.is_some() {
        // Its degradations are drawn in the standardised units of the raw channels, which a
        // model behind a front-end does not keep.
        anyhow::bail!("{}: robustness of a model behind a feature front-end (--features) is not supported yet", a.model.display());
    }
    let ds = load_classification(&a.data)?;
    model.check_compatible(&ds)?;
    let part = held_out(model.holdout(), &ds, &a.data, &a.split)?;
    crate::protocol::refuse_out_over_input(&a.out, &a.data)?;
    let _lock = crate::protocol::lock_out(&a.out)?;
    if part.is_empty() {
        anyhow::bail!("{} ({}) holds no samples", a.data, a.split);
    }
    let payload = match a.payload.as_deref() {
        None => None,
        Some(spec) => {
            let levels = parse_range("--payload", spec)?;
            let p = Payload::new(force_channels(&model, a.force_channels.as_deref())?, parse_swing(&a.swing)?, &model.manifest.standardizer)?;
            Some((levels, p))
        }
    };
    let plan = RobustnessPlan {
        scenarios: Scenario::parse_list(&a.scenarios)?,
        sweeps: a.sweeps.iter().map(|s| SweepSpec::parse(s)).collect::<Result<_, _>>()?,
        payload,
        seed: a.seed,
    };
    touchstone_data::note!("robustness: {} on {} ({}, {} samples)", model.manifest.model, a.data, a.split, part.len());
    let mut r = evaluate(&model, &part, &plan, |msg| touchstone_data::note!("robustness: {msg}"))?;
    r.data = a.data.clone();
    r.split = a.split.clone();
    write(&a.out, &r)?;
    Ok(r)
}
