//! Generated episodes → the generic `npz` dataset directory (`DIR/data.npz` + `DIR/data.toml`).

use crate::runner::RunStats;
use crate::Result;
use ndarray::Array3;
use std::path::Path;
use touchstone_data::formats::npz::{self, Manifest, WriteTargets};

/// A generated dataset's targets.
pub enum Labels {
    /// Class indices (terrain).
    Classes(Vec<i64>),
    /// Real values (stiffness, N/m).
    Reals(Vec<f32>),
}

/// A simulated dataset, ready to be written as an `npz:` folder.
pub struct GeneratedDataset {
    /// `[episodes, steps, channels]`.
    pub x: Array3<f32>,
    /// One target per episode.
    pub y: Labels,
    /// The group (object or run) of each episode, so splits keep groups together.
    pub groups: Option<Vec<i64>>,
    /// The manifest (channels, modalities, classes, the parameter table).
    pub manifest: Manifest,
    /// How the run went (episodes, redraws, time).
    pub stats: RunStats,
}

impl GeneratedDataset {
    /// Stacks per-episode `[steps × channels]` row-major signals.
    pub fn stack(signals: &[Vec<f32>], steps: usize, channels: usize) -> Array3<f32> {
        let mut flat = Vec::with_capacity(signals.len() * steps * channels);
        for s in signals {
            assert_eq!(s.len(), steps * channels, "episode signal has the wrong size");
            flat.extend_from_slice(s);
        }
        Array3::from_shape_vec((signals.len(), steps, channels), flat).expect("shape checked above")
    }
}

/// Writes the dataset directory atomically (arrays, then manifest).
pub fn write_dataset(dir: &Path, data: &GeneratedDataset) -> Result<()> {
    let y = match &data.y {
        Labels::Classes(v) => WriteTargets::Classes(v),
        Labels::Reals(v) => WriteTargets::Reals(v),
    };
    npz::write(dir, &data.x, y, data.groups.as_deref(), &data.manifest)?;
    Ok(())
}

/// `[simulation]` table common to both generators.
pub fn provenance(generator: &str, seed: u64, stats: &RunStats, extra: impl serde::Serialize) -> Result<toml::Value> {
    #[derive(serde::Serialize)]
    struct Header<'a, E> {
        generator: &'a str,
        engine: String,
        seed: u64,
        episodes: usize,
        redrawn_diverged: usize,
        #[serde(flatten)]
        extra: E,
    }
    let header = Header {
        generator,
        engine: format!("MuJoCo {}", crate::mujoco_version().unwrap_or_else(|| "?".into())),
        seed,
        episodes: stats.episodes,
        redrawn_diverged: stats.redrawn,
        extra,
    };
    toml::Value::try_from(header).map_err(|e| crate::SimError::Invalid(format!("manifest: {e}")))
}
