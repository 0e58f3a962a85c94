//! `touchstone cluster` and `touchstone silhouette`: thin wrappers over
//! `touchstone_eval::clustering`.

use anyhow::Result;
use touchstone_eval::clustering::{self, ClusterRunOptions, SilhouetteOptions};

pub fn cluster(o: &ClusterRunOptions) -> Result<()> {
    let report = clustering::cluster(o)?;
    say!("{}", clustering::markdown(&report).trim_end());
    say!("report: {}", o.common.out.join("report.json").display());
    Ok(())
}

pub fn silhouette(o: &SilhouetteOptions) -> Result<()> {
    let report = clustering::silhouette(o)?;
    for r in &report.rows {
        say!("{} clusters: silhouette {:.4}", r.clusters, r.silhouette);
    }
    say!("report: {}", o.common.out.join("report.json").display());
    Ok(())
}
