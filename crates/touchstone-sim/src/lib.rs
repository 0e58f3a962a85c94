//! Haptic episodes simulated in MuJoCo 3.17 (through `mujoco-rs`, behind the `mujoco` feature).
//!
//! Two generators, each a model written by this crate as MJCF text from its parameters:
//! - [`gripper`]: a two-finger under-actuated soft gripper squeezing an object whose stiffness k
//!   (N/m) is the regression label; two finger IMUs, 200 samples × 12 channels.
//! - [`terrain`]: a compliant foot on a leg stepping onto terrain patches of eight classes named
//!   after the PUTany terrains; a 6-axis force/torque sensor, 160 samples × 6 channels.
//!
//! Every episode draws its own physical parameters from a seeded RNG derived from
//! (dataset seed, episode index, attempt), so a dataset is the same whatever the thread count.
//! Episodes whose simulation diverged (MuJoCo's bad-acceleration warning or a non-finite reading)
//! are re-drawn, never kept. The generators write the project's generic `npz` directory format.
// Every dependency is used (checked here for normal dependencies; dev-dependencies by the tests).
#![cfg_attr(not(test), deny(unused_crate_dependencies))]
// Every public item is documented (the docs are the API reference: docs.rs, `cargo doc`).
#![deny(missing_docs)]

pub mod dataset;
pub mod gripper;
#[cfg(feature = "mujoco")]
mod mj;
pub mod params;
pub mod runner;
pub mod terrain;

pub use dataset::{write_dataset, GeneratedDataset};
pub use params::{ParamRange, Uniform};
pub use runner::{run_episodes, RunStats};

/// Why a simulation could not run.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The build has no MuJoCo (the `mujoco` feature is off).
    #[error("this build has no MuJoCo: rebuild with `--features mujoco` after scripts/setup-mujoco.sh")]
    NoMujoco,
    /// MuJoCo refused the generated MJCF model.
    #[error("MuJoCo rejected the generated model: {0}")]
    Model(String),
    /// An episode's simulation diverged in every draw the generator allows.
    #[error("episode {index}: the simulation diverged in {attempts} consecutive draws ({last})")]
    Diverged {
        /// The episode.
        index: usize,
        /// Draws tried.
        attempts: usize,
        /// What the last draw reported.
        last: String,
    },
    /// A refused request (an unknown shape, zero episodes, …).
    #[error("{0}")]
    Invalid(String),
    /// Writing the dataset failed.
    #[error(transparent)]
    Data(#[from] touchstone_data::DataError),
}

/// `Result` with [`SimError`].
pub type Result<T> = std::result::Result<T, SimError>;

/// Why one draw of an episode was thrown away.
#[derive(Debug, Clone)]
pub struct Divergence(pub String);

/// The version string of the linked MuJoCo library, or `None` in a build without it.
pub fn mujoco_version() -> Option<String> {
    #[cfg(feature = "mujoco")]
    {
        Some(mj::version())
    }
    #[cfg(not(feature = "mujoco"))]
    {
        None
    }
}

#[cfg(all(test, not(feature = "mujoco")))]
mod tests {
    #[test]
    fn without_mujoco_simulating_is_a_clear_error() {
        let cfg = crate::terrain::TerrainConfig { episodes: 2, ..Default::default() };
        let e = crate::terrain::generate(&cfg, &|_| {}).err().unwrap().to_string();
        assert!(e.contains("--features mujoco") && e.contains("setup-mujoco.sh"), "{e}");
    }
}
