//! `touchstone cluster` and `touchstone silhouette`: thin wrappers over
//! `touchstone_eval::clustering`.

use anyhow::Result;
use clap::Args;
use std::path::PathBuf;
use touchstone_eval::clustering::{self, ClusterOptions};
use touchstone_eval::protocol::load_classification;

#[derive(Args, Debug)]
pub struct ClusterFlags {
    #[arg(long)]
    pub data: String,
    /// Input scaling per feature: standard, quantile (rank-based, robust to outliers), series (z-normalise each series), none.
    #[arg(long, default_value = "standard")]
    pub scale: String,
    /// Reduce the classical baselines' inputs to D truncated-SVD dimensions first (DEC keeps the signals).
    #[arg(long)]
    pub svd: Option<usize>,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Spectral clustering affinity: knn:M (symmetrised M-nearest-neighbour graph) or rbf.
    #[arg(long, default_value = "knn:10")]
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
    #[arg(long)]
    pub out: PathBuf,
}

impl ClusterFlags {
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
            show_progress: true,
        })
    }
}

pub fn cluster(flags: &ClusterFlags, methods: &str, clusters: Option<usize>, seeds: usize) -> Result<()> {
    let names = clustering::parse_methods(methods)?;
    let ds = load_classification(&flags.data)?;
    let k = clusters.unwrap_or_else(|| ds.n_classes());
    let report = clustering::benchmark(&ds, &flags.data, &names, k, &flags.options(seeds)?, &flags.out)?;
    say!("{}", clustering::markdown(&report).trim_end());
    say!("report: {}", flags.out.join("report.json").display());
    Ok(())
}

pub fn silhouette(flags: &ClusterFlags, method: &str, clusters: &str) -> Result<()> {
    let names = clustering::parse_methods(method)?;
    if names.len() != 1 {
        anyhow::bail!("silhouette: name one method (got {})", names.join(","));
    }
    let counts = clustering::parse_counts(clusters)?;
    let ds = load_classification(&flags.data)?;
    let report = clustering::silhouette_analysis(&ds, &flags.data, &names[0], &counts, &flags.options(1)?, &flags.out)?;
    for r in &report.rows {
        say!("{} clusters: silhouette {:.4}", r.clusters, r.silhouette);
    }
    say!("report: {}", flags.out.join("report.json").display());
    Ok(())
}
