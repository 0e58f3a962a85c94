//! The unsupervised pipeline behind `touchstone cluster` and `touchstone silhouette`: a dataset's
//! signals become scaled points, each named method groups them (over several seeds), and the
//! groupings are scored against the true labels and drawn (t-SNE coloured by cluster and by
//! label, silhouette plots).
//!
//! Protocol: with a dataset that has its own train/test split (UCR sets), methods fit on the
//! train rows and the test rows are scored, each taking its nearest cluster mean (as Holder et
//! al. 2023 score k-means); otherwise (BiGS V2 pooled) all rows are clustered and scored.

use crate::plot;
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::time::Instant;
use touchstone_classic::cluster::{Affinity, Agglomerative, Birch, GaussianMixture, KMeans, Linkage, Spectral, TruncatedSvd};
use touchstone_data::clustering::{cluster_scores, silhouette_samples, Clustering, FitClusters, Points, Scaler, Scaling};
use touchstone_data::io::{write_atomic, write_json_atomic};
use touchstone_data::metrics::mean_sd;
use touchstone_data::{Dataset, Partition};
use touchstone_models::dec::{DecConfig, EncoderKind};
use touchstone_models::{ModelError, Result};

/// Every method `cluster --method all` runs, in report order.
pub const METHODS: &[&str] = &["dec-raw", "dec-latent", "kmeans", "gmm", "birch", "agglomerative", "ward", "spectral"];

/// How the clustering benchmark treats the data (stored in its report).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ClusterOptions {
    /// How rows are scaled before clustering.
    pub scaling: Scaling,
    /// Reduce the classical baselines' inputs to this many truncated-SVD dimensions first.
    pub svd: Option<usize>,
    /// Seeds each method runs with (the report gives means and SDs).
    pub seeds: usize,
    /// The first seed.
    pub seed: u64,
    /// Spectral affinity: `rbf` or `knn:M`.
    pub affinity: String,
    /// DEC's pretraining epochs (`None`: its default).
    pub dec_pretrain_epochs: Option<usize>,
    /// DEC's refinement batch (`None`: its default).
    pub dec_batch: Option<usize>,
    /// DEC's most refinement steps (`None`: its default).
    pub dec_max_steps: Option<usize>,
    /// Progress bars on stderr.
    pub show_progress: bool,
}

impl Default for ClusterOptions {
    fn default() -> Self {
        ClusterOptions {
            scaling: Scaling::Standard,
            svd: None,
            seeds: 1,
            seed: 0,
            affinity: "knn:10".into(),
            dec_pretrain_epochs: None,
            dec_batch: None,
            dec_max_steps: None,
            show_progress: false,
        }
    }
}

impl ClusterOptions {
    fn dec(&self, encoder: EncoderKind, channels: usize) -> DecConfig {
        let mut c = DecConfig::new(encoder, channels).with_show_progress(self.show_progress);
        if let Some(e) = self.dec_pretrain_epochs {
            c = c.with_pretrain_epochs(e);
        }
        if let Some(b) = self.dec_batch {
            c = c.with_batch_size(b);
        }
        if let Some(s) = self.dec_max_steps {
            c = c.with_max_steps(s);
        }
        c
    }

    fn affinity(&self) -> Result<Affinity> {
        match self.affinity.as_str() {
            "rbf" => Ok(Affinity::Rbf(None)),
            a => a
                .strip_prefix("knn:")
                .and_then(|m| m.parse().ok())
                .map(Affinity::NearestNeighbours)
                .ok_or_else(|| ModelError::Invalid(format!("--affinity `{a}`: expected rbf or knn:M"))),
        }
    }
}

/// The method named `name`, for signals of `channels` channels and `steps` steps.
pub fn method(name: &str, channels: usize, steps: usize, opts: &ClusterOptions) -> Result<Box<dyn FitClusters>> {
    // Static readings (one step) get a fully connected autoencoder, time series a convolutional one.
    let latent_kind = if steps > 1 { EncoderKind::Conv } else { EncoderKind::Dense };
    Ok(match name {
        "dec-raw" => Box::new(opts.dec(EncoderKind::None, channels)),
        "dec-latent" => Box::new(opts.dec(latent_kind, channels)),
        "kmeans" => Box::new(KMeans::default()),
        "gmm" => Box::new(GaussianMixture::default()),
        "birch" => Box::new(Birch::default()),
        "agglomerative" => Box::new(Agglomerative { linkage: Linkage::Average }),
        "ward" => Box::new(Agglomerative { linkage: Linkage::Ward }),
        "spectral" => Box::new(Spectral { affinity: opts.affinity()?, ..Spectral::default() }),
        other => return Err(ModelError::Invalid(format!("unknown clustering method `{other}`: expected one of {}, or all", METHODS.join(", ")))),
    })
}

/// Groups equal-length `signals` into `k` clusters with the method `name`, on inputs scaled (and
/// SVD-reduced, for a baseline, when `opts.svd` asks) as `cluster` prepares them: the Python
/// package's `fit_predict`.
pub fn cluster_signals(signals: &[&touchstone_data::Signal], name: &str, k: usize, opts: &ClusterOptions) -> Result<Clustering> {
    let raw = Points::from_signals("the data", signals)?;
    let channels = signals.first().map(|s| s.channels).unwrap_or(1);
    let scaled = Scaler::fit(opts.scaling, &raw, channels).apply(&raw);
    let x = match opts.svd {
        Some(dims) if !is_dec(name) => TruncatedSvd::fit(&scaled, dims)?.transform(&scaled)?,
        _ => scaled,
    };
    method(name, channels, raw.d / channels.max(1), opts)?.fit_clusters(&x, k, opts.seed).map_err(Into::into)
}

/// `all` or a comma-separated list, checked.
pub fn parse_methods(list: &str) -> Result<Vec<String>> {
    if list == "all" {
        return Ok(METHODS.iter().map(|s| s.to_string()).collect());
    }
    let names: Vec<String> = list.split(',').map(|s| s.trim().to_string()).filter(|s| !s.is_empty()).collect();
    for n in &names {
        if !METHODS.contains(&n.as_str()) {
            return Err(ModelError::Invalid(format!("unknown clustering method `{n}`: expected one of {}, or all", METHODS.join(", "))));
        }
    }
    if names.is_empty() {
        return Err(ModelError::Invalid("--method: no method named".into()));
    }
    Ok(names)
}

fn is_dec(name: &str) -> bool {
    name.starts_with("dec-")
}

/// The data as the methods see it: scaled fit rows (and scored rows), their labels, and the
/// baselines' SVD-reduced copies.
pub struct ClusterInputs {
    /// The scaled rows the methods fit on.
    pub fit: Points,
    /// Their true classes.
    pub fit_labels: Vec<usize>,
    /// Rows scored when they are not the fit rows (the test split).
    pub scored: Option<(Points, Vec<usize>)>,
    /// The SVD-reduced fit rows, scored rows and explained fractions (when `svd` is set).
    pub reduced: Option<(Points, Option<Points>, Vec<f64>)>,
    /// Channels of the signals.
    pub channels: usize,
    /// Time steps of the signals.
    pub steps: usize,
    /// Class names.
    pub class_names: Vec<String>,
}

impl ClusterInputs {
    /// Scales (and reduces) `ds` as `opts` ask; an error for a dataset without classes.
    pub fn new(ds: &Dataset, opts: &ClusterOptions) -> Result<ClusterInputs> {
        ds.require_classification()?;
        let (fit_ds, score_ds) = if ds.has_own_split() {
            (ds.subset(&ds.partition_indices(Partition::Train)), Some(ds.subset(&ds.partition_indices(Partition::Test))))
        } else {
            (ds.clone(), None)
        };
        let raw = Points::from_dataset(&fit_ds)?;
        let channels = ds.n_channels();
        let scaler = Scaler::fit(opts.scaling, &raw, channels);
        let fit = scaler.apply(&raw);
        let scored = match &score_ds {
            Some(t) => {
                let p = Points::from_dataset(t)?;
                if p.d != raw.d {
                    return Err(ModelError::Invalid(format!(
                        "{}: test signals have {} values, train signals {}: equal lengths needed",
                        ds.name, p.d, raw.d
                    )));
                }
                Some((scaler.apply(&p), t.labels()?))
            }
            None => None,
        };
        let reduced = match opts.svd {
            Some(dims) => {
                let svd = TruncatedSvd::fit(&fit, dims)?;
                let f = svd.transform(&fit)?;
                let s = scored.as_ref().map(|(p, _)| svd.transform(p)).transpose()?;
                Some((f, s, svd.explained.clone()))
            }
            None => None,
        };
        Ok(ClusterInputs {
            fit,
            fit_labels: fit_ds.labels()?,
            scored,
            reduced,
            channels,
            steps: raw.d / channels.max(1),
            class_names: ds.class_names.clone(),
        })
    }

    /// The fit and scored rows a method sees (DEC: the scaled signals; baselines: after SVD).
    fn inputs(&self, name: &str) -> (&Points, Option<&Points>) {
        match (&self.reduced, is_dec(name)) {
            (Some((f, s, _)), false) => (f, s.as_ref()),
            _ => (&self.fit, self.scored.as_ref().map(|(p, _)| p)),
        }
    }

    fn scored_labels(&self) -> &[usize] {
        self.scored.as_ref().map_or(&self.fit_labels, |(_, l)| l)
    }
}

/// One method, one seed.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SeedResult {
    /// The seed.
    pub seed: u64,
    /// Cluster accuracy (best one-to-one matching of clusters to classes).
    pub accuracy: f64,
    /// Normalised mutual information.
    pub nmi: f64,
    /// Purity.
    pub purity: f64,
    /// Adjusted Rand index.
    pub ari: f64,
    /// Mean silhouette coefficient.
    pub silhouette: f64,
    /// Wall time, s.
    pub seconds: f64,
}

/// One method over all seeds (the contract fields are the means).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct MethodResult {
    /// The method's name.
    pub name: String,
    /// Mean cluster accuracy over the seeds.
    pub accuracy: f64,
    /// Mean NMI.
    pub nmi: f64,
    /// Mean purity.
    pub purity: f64,
    /// Mean ARI.
    pub ari: f64,
    /// Mean silhouette.
    pub silhouette: f64,
    /// SD of the accuracy over the seeds.
    pub sd_accuracy: f64,
    /// SD of the NMI.
    pub sd_nmi: f64,
    /// SD of the purity.
    pub sd_purity: f64,
    /// SD of the ARI.
    pub sd_ari: f64,
    /// SD of the silhouette.
    pub sd_silhouette: f64,
    /// Where the silhouette was measured: `input` (scaled signals), `svd` or `latent` (DEC).
    pub silhouette_space: String,
    /// Mean wall time per seed, s.
    pub seconds: f64,
    /// Each seed's figures.
    pub seeds: Vec<SeedResult>,
}

/// `cluster`'s `report.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ClusterReport {
    /// The data spec.
    pub data: String,
    /// Clusters asked for.
    pub clusters: usize,
    /// Rows clustered.
    pub n_fit: usize,
    /// Rows scored.
    pub n_scored: usize,
    /// Features per row.
    pub features: usize,
    /// `all` (every row clustered and scored) or `train` (test rows scored by nearest cluster mean).
    pub fit_on: String,
    /// Which rows were scored: `all` or `test`.
    pub scored_on: String,
    /// The options it ran with.
    pub options: ClusterOptions,
    /// Fraction of the squared norm the SVD components keep (when `--svd`).
    pub svd_explained: Option<f64>,
    /// Every method's figures, in run order.
    pub methods: Vec<MethodResult>,
}

/// One method run on one seed: its scores, the grouping and what the plots need.
struct Run {
    result: SeedResult,
    clustering: Clustering,
    /// Cluster of every scored row.
    pred: Vec<usize>,
    /// Per-sample silhouettes of the scored rows (empty when undefined: fewer than 2 clusters used).
    silhouettes: Vec<f64>,
    space: &'static str,
}

fn run_one(prep: &ClusterInputs, name: &str, k: usize, seed: u64, opts: &ClusterOptions) -> Result<Run> {
    let m = method(name, prep.channels, prep.steps, opts)?;
    let (fit, scored) = prep.inputs(name);
    let t0 = Instant::now();
    let clustering = m.fit_clusters(fit, k, seed)?;
    let seconds = t0.elapsed().as_secs_f64();
    let pred = match scored {
        Some(p) => clustering.assign(p)?,
        None => clustering.labels.clone(),
    };
    let s = cluster_scores(prep.scored_labels(), &pred)?;
    // Silhouette where the method grouped: DEC's latent space, or its (possibly SVD-reduced) input.
    let input_space = if prep.reduced.is_some() && !is_dec(name) { "svd" } else { "input" };
    let (points, space) = match (&clustering.embedding, scored) {
        (Some(e), None) => (e, "latent"),
        (_, Some(p)) => (p, input_space),
        (None, None) => (fit, input_space),
    };
    // Undefined (all rows in one cluster): NaN, written as null, never a made-up 0.
    let silhouettes = silhouette_samples(points, &pred).unwrap_or_default();
    let silhouette = if silhouettes.is_empty() { f64::NAN } else { silhouettes.iter().sum::<f64>() / silhouettes.len() as f64 };
    let result = SeedResult { seed, accuracy: s.accuracy, nmi: s.nmi, purity: s.purity, ari: s.ari, silhouette, seconds };
    Ok(Run { result, clustering, pred, silhouettes, space })
}

fn summarise(name: &str, seeds: Vec<SeedResult>, space: &str) -> MethodResult {
    let col = |f: fn(&SeedResult) -> f64| mean_sd(&seeds.iter().map(f).collect::<Vec<_>>());
    let (accuracy, sd_accuracy) = col(|s| s.accuracy);
    let (nmi, sd_nmi) = col(|s| s.nmi);
    let (purity, sd_purity) = col(|s| s.purity);
    let (ari, sd_ari) = col(|s| s.ari);
    let (silhouette, sd_silhouette) = col(|s| s.silhouette);
    let seconds = seeds.iter().map(|s| s.seconds).sum::<f64>() / seeds.len().max(1) as f64;
    MethodResult {
        name: name.into(),
        accuracy,
        nmi,
        purity,
        ari,
        silhouette,
        sd_accuracy,
        sd_nmi,
        sd_purity,
        sd_ari,
        sd_silhouette,
        silhouette_space: space.into(),
        seconds,
        seeds,
    }
}

fn xy(p: &Points) -> Vec<(f64, f64)> {
    (0..p.n).map(|i| (p.row(i)[0], p.row(i)[1])).collect()
}

/// Runs every method of `names` over `opts.seeds` seeds; writes `report.json`, `report.md` and
/// the t-SNE pictures into `out`.
pub fn benchmark(ds: &Dataset, data_spec: &str, names: &[String], k: usize, opts: &ClusterOptions, out: &Path) -> Result<ClusterReport> {
    if opts.seeds == 0 {
        return Err(ModelError::Invalid("--seeds must be at least 1".into()));
    }
    std::fs::create_dir_all(out).map_err(|e| touchstone_data::DataError::io(out, e))?;
    let prep = ClusterInputs::new(ds, opts)?;
    let scored_rows = prep.scored.as_ref().map(|(p, _)| p).unwrap_or(&prep.fit);
    // One t-SNE of the scored inputs for every method's picture (and DEC's latent its own).
    let tsne_input = touchstone_classic::tsne::tsne_2d(scored_rows, opts.seed)?;
    let labels_xy = xy(&tsne_input);
    plot::category_scatter_png(
        &out.join("tsne-input-labels.png"),
        &format!("{}: t-SNE of the inputs, true labels", ds.name),
        &labels_xy,
        prep.scored_labels(),
        &prep.class_names,
    )?;
    let mut methods = Vec::new();
    for name in names {
        let mut seeds = Vec::new();
        let mut space = "";
        for s in 0..opts.seeds as u64 {
            let seed = opts.seed + s;
            let Run { result: r, clustering: c, pred, space: sp, .. } = run_one(&prep, name, k, seed, opts)?;
            touchstone_data::note!(
                "{name} seed {seed}: accuracy {:.4} nmi {:.4} purity {:.4} ari {:.4} silhouette {:.4} ({:.1} s)",
                r.accuracy,
                r.nmi,
                r.purity,
                r.ari,
                r.silhouette,
                r.seconds
            );
            if s == 0 {
                let cluster_names: Vec<String> = (0..k).map(|i| format!("cluster {i}")).collect();
                plot::category_scatter_png(
                    &out.join(format!("tsne-input-{name}.png")),
                    &format!("{name}: clusters on the t-SNE of the inputs"),
                    &labels_xy,
                    &pred,
                    &cluster_names,
                )?;
                if let (Some(e), None) = (&c.embedding, &prep.scored) {
                    let t = touchstone_classic::tsne::tsne_2d(e, opts.seed)?;
                    let lxy = xy(&t);
                    plot::category_scatter_png(
                        &out.join(format!("tsne-latent-{name}-clusters.png")),
                        &format!("{name}: t-SNE of the latent space, clusters"),
                        &lxy,
                        &pred,
                        &cluster_names,
                    )?;
                    plot::category_scatter_png(
                        &out.join(format!("tsne-latent-{name}-labels.png")),
                        &format!("{name}: t-SNE of the latent space, true labels"),
                        &lxy,
                        prep.scored_labels(),
                        &prep.class_names,
                    )?;
                }
            }
            seeds.push(r);
            space = sp;
        }
        methods.push(summarise(name, seeds, space));
    }
    let report = ClusterReport {
        data: data_spec.into(),
        clusters: k,
        n_fit: prep.fit.n,
        n_scored: scored_rows.n,
        features: prep.fit.d,
        fit_on: if prep.scored.is_some() { "train" } else { "all" }.into(),
        scored_on: if prep.scored.is_some() { "test" } else { "all" }.into(),
        options: opts.clone(),
        svd_explained: prep.reduced.as_ref().map(|r| r.2.iter().sum()),
        methods,
    };
    write_json_atomic(&out.join("report.json"), &report)?;
    write_atomic(&out.join("report.md"), markdown(&report).as_bytes())?;
    Ok(report)
}

/// The report as Markdown (`report.md`).
pub fn markdown(r: &ClusterReport) -> String {
    let mut s = format!(
        "# Clustering: {}\n\n{} clusters; fitted on {} ({} rows), scored on {} ({} rows); {} features, scaling {:?}{}; mean ± SD over {} seed(s) from {}.\n\n",
        r.data,
        r.clusters,
        r.fit_on,
        r.n_fit,
        r.scored_on,
        r.n_scored,
        r.features,
        r.options.scaling,
        r.options.svd.map_or(String::new(), |d| format!(", baselines on {d} SVD dimensions ({:.1} % of the squared norm)", 100.0 * r.svd_explained.unwrap_or(0.0))),
        r.options.seeds,
        r.options.seed
    );
    s += "| method | accuracy | NMI | purity | ARI | silhouette (space) | seconds |\n|---|---|---|---|---|---|---|\n";
    for m in &r.methods {
        s += &format!(
            "| {} | {:.4} ± {:.4} | {:.4} ± {:.4} | {:.4} ± {:.4} | {:.4} ± {:.4} | {:.4} ({}) | {:.1} |\n",
            m.name, m.accuracy, m.sd_accuracy, m.nmi, m.sd_nmi, m.purity, m.sd_purity, m.ari, m.sd_ari, m.silhouette, m.silhouette_space, m.seconds
        );
    }
    s
}

/// One row of the silhouette analysis.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SilhouetteRow {
    /// Clusters.
    pub clusters: usize,
    /// Mean silhouette coefficient.
    pub silhouette: f64,
    /// Cluster accuracy against the classes.
    pub accuracy: f64,
    /// NMI against the classes.
    pub nmi: f64,
    /// Purity against the classes.
    pub purity: f64,
    /// ARI against the classes.
    pub ari: f64,
}

/// `silhouette`'s `report.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SilhouetteReport {
    /// The data spec.
    pub data: String,
    /// The clustering method.
    pub method: String,
    /// Where the silhouette was measured: `input`, `svd` or `latent`.
    pub silhouette_space: String,
    /// The options it ran with.
    pub options: ClusterOptions,
    /// One row per number of clusters.
    pub rows: Vec<SilhouetteRow>,
}

/// The silhouette score of `name` for each cluster count in `counts` (thesis table 5.4), with a
/// per-sample silhouette plot for each and the score against the count.
pub fn silhouette_analysis(
    ds: &Dataset,
    data_spec: &str,
    name: &str,
    counts: &[usize],
    opts: &ClusterOptions,
    out: &Path,
) -> Result<SilhouetteReport> {
    std::fs::create_dir_all(out).map_err(|e| touchstone_data::DataError::io(out, e))?;
    let prep = ClusterInputs::new(ds, opts)?;
    let mut rows = Vec::new();
    let mut space = "";
    for &k in counts {
        let Run { result: r, pred, silhouettes: sil, space: sp, .. } = run_one(&prep, name, k, opts.seed, opts)?;
        touchstone_data::note!("{name} with {k} clusters: silhouette {:.4} (accuracy {:.4}, nmi {:.4})", r.silhouette, r.accuracy, r.nmi);
        if !sil.is_empty() {
            plot::silhouette_png(
                &out.join(format!("silhouette-k{k}.png")),
                &format!("{name}, {k} clusters: mean silhouette {:.3}", r.silhouette),
                &sil,
                &pred,
            )?;
        }
        rows.push(SilhouetteRow { clusters: k, silhouette: r.silhouette, accuracy: r.accuracy, nmi: r.nmi, purity: r.purity, ari: r.ari });
        space = sp;
    }
    let series = [plot::Series { name: name.into(), points: rows.iter().map(|r| (r.clusters as f64, r.silhouette)).collect() }];
    plot::line_chart_png(
        &out.join("silhouette.png"),
        &format!("{}: silhouette against the number of clusters", ds.name),
        "clusters",
        "mean silhouette",
        &series,
        None,
    )?;
    let report = SilhouetteReport { data: data_spec.into(), method: name.into(), silhouette_space: space.into(), options: opts.clone(), rows };
    write_json_atomic(&out.join("report.json"), &report)?;
    let mut md = format!("# Silhouette analysis: {} ({name}, silhouette in the {} space)\n\n| clusters | silhouette | accuracy | NMI | purity | ARI |\n|---|---|---|---|---|---|\n", data_spec, report.silhouette_space);
    for r in &report.rows {
        md += &format!("| {} | {:.4} | {:.4} | {:.4} | {:.4} | {:.4} |\n", r.clusters, r.silhouette, r.accuracy, r.nmi, r.purity, r.ari);
    }
    write_atomic(&out.join("report.md"), md.as_bytes())?;
    Ok(report)
}

/// `2..7` (inclusive) or a comma-separated list.
pub fn parse_counts(s: &str) -> Result<Vec<usize>> {
    let bad = || ModelError::Invalid(format!("--clusters `{s}`: expected FROM..TO (inclusive, e.g. 2..7) or a comma-separated list of counts ≥ 2"));
    let v: Vec<usize> = match s.split_once("..") {
        Some((a, b)) => {
            let (a, b): (usize, usize) = (a.trim().parse().map_err(|_| bad())?, b.trim().parse().map_err(|_| bad())?);
            (a..=b).collect()
        }
        None => s.split(',').map(|x| x.trim().parse().map_err(|_| bad())).collect::<Result<_>>()?,
    };
    if v.is_empty() || v.iter().any(|&k| k < 2) {
        return Err(bad());
    }
    Ok(v)
}

// ---- The `cluster` and `silhouette` experiments ----

/// What `cluster` and `silhouette` share: the data, how its points are prepared, the methods'
/// settings, and the report folder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, clap::Args)]
pub struct ClusterDataOptions {
    /// Data spec FORMAT:PATH[?key=value&...]
    #[arg(long)]
    pub data: String,
    /// Input scaling per feature: standard, quantile (rank-based, robust to outliers), series (z-normalise each series), none.
    #[arg(long, default_value_t = ClusterDataOptions::default().scale)]
    pub scale: String,
    /// Reduce the classical baselines' inputs to D truncated-SVD dimensions first (DEC keeps the signals).
    #[arg(long)]
    pub svd: Option<usize>,
    /// The first seed (`cluster --seeds N` runs seed, seed+1, ...).
    #[arg(long, default_value_t = ClusterDataOptions::default().seed)]
    pub seed: u64,
    /// Spectral clustering affinity: knn:M (symmetrised M-nearest-neighbour graph) or rbf.
    #[arg(long, default_value_t = ClusterDataOptions::default().affinity)]
    pub affinity: String,
    /// DEC: autoencoder pretraining epochs (default 60).
    #[arg(long)]
    pub dec_epochs: Option<usize>,
    /// DEC: refinement batch size (default 16).
    #[arg(long)]
    pub dec_batch: Option<usize>,
    /// DEC: most refinement steps (default 5000).
    #[arg(long)]
    pub dec_steps: Option<usize>,
    /// Report folder.
    #[arg(long)]
    pub out: std::path::PathBuf,
}

impl Default for ClusterDataOptions {
    fn default() -> Self {
        let d = ClusterOptions::default();
        ClusterDataOptions {
            data: String::new(),
            scale: "standard".into(),
            svd: d.svd,
            seed: d.seed,
            affinity: d.affinity,
            dec_epochs: None,
            dec_batch: None,
            dec_steps: None,
            out: Default::default(),
        }
    }
}

impl ClusterDataOptions {
    /// The pipeline's options for `seeds` seeds.
    fn options(&self, seeds: usize) -> Result<ClusterOptions> {
        Ok(ClusterOptions {
            scaling: self.scale.parse()?,
            svd: self.svd,
            seeds,
            seed: self.seed,
            affinity: self.affinity.clone(),
            dec_pretrain_epochs: self.dec_epochs,
            dec_batch: self.dec_batch,
            dec_max_steps: self.dec_steps,
            show_progress: std::io::IsTerminal::is_terminal(&std::io::stderr()),
        })
    }
}

/// `touchstone cluster`'s options.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, clap::Args)]
pub struct ClusterRunOptions {
    /// The data, its preparation and the report folder.
    #[command(flatten)]
    #[serde(flatten)]
    pub common: ClusterDataOptions,
    /// dec-raw, dec-latent, kmeans, gmm, birch, agglomerative, ward, spectral (comma-separated) or all.
    #[arg(long, default_value_t = ClusterRunOptions::default().method)]
    pub method: String,
    /// Number of clusters (default: the number of classes).
    #[arg(long)]
    pub clusters: Option<usize>,
    /// Report means over this many seeds (seed, seed+1, ...).
    #[arg(long, default_value_t = ClusterRunOptions::default().seeds)]
    pub seeds: usize,
}

impl Default for ClusterRunOptions {
    fn default() -> Self {
        ClusterRunOptions { common: ClusterDataOptions::default(), method: "all".into(), clusters: None, seeds: 1 }
    }
}

/// `cluster`: every named method over `seeds` seeds, scored against the labels.
pub fn cluster(o: &ClusterRunOptions) -> anyhow::Result<ClusterReport> {
    let names = parse_methods(&o.method)?;
    let ds = crate::protocol::load_classification(&o.common.data)?;
    let k = o.clusters.unwrap_or_else(|| ds.n_classes());
    Ok(benchmark(&ds, &o.common.data, &names, k, &o.common.options(o.seeds)?, &o.common.out)?)
}

/// `touchstone silhouette`'s options.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, clap::Args)]
pub struct SilhouetteOptions {
    /// The data, its preparation and the report folder.
    #[command(flatten)]
    #[serde(flatten)]
    pub common: ClusterDataOptions,
    /// The one clustering method to score.
    #[arg(long, default_value_t = SilhouetteOptions::default().method)]
    pub method: String,
    /// FROM..TO (inclusive) or a comma-separated list.
    #[arg(long, default_value_t = SilhouetteOptions::default().clusters)]
    pub clusters: String,
}

impl Default for SilhouetteOptions {
    fn default() -> Self {
        SilhouetteOptions { common: ClusterDataOptions::default(), method: "dec-latent".into(), clusters: "2..7".into() }
    }
}

/// `silhouette`: one method's silhouette for each number of clusters.
pub fn silhouette(o: &SilhouetteOptions) -> anyhow::Result<SilhouetteReport> {
    let names = parse_methods(&o.method)?;
    if names.len() != 1 {
        anyhow::bail!("silhouette: name one method (got {})", names.join(","));
    }
    let counts = parse_counts(&o.clusters)?;
    let ds = crate::protocol::load_classification(&o.common.data)?;
    Ok(silhouette_analysis(&ds, &o.common.data, &names[0], &counts, &o.common.options(1)?, &o.common.out)?)
}
