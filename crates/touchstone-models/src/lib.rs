//! Touchstone's models: training, the model folder and prediction, over the networks of
//! `touchstone-nn` and the CPU engine of `touchstone-fast`.
//!
//! [`train`] holds the training loop (on the fast engine for HAPTR / HAPTR2, else burn);
//! [`artifact`] the on-disk model directory; [`mod@fit`] a model trained on a dataset; [`infer`]
//! prediction and latency measurement; [`dec`] Deep Embedded Clustering. The networks
//! ([`haptr`], [`fusion`], [`tcn`], [`stiffness`], [`spectro`]), the [`registry`] and
//! [`batch`] are `touchstone-nn`'s and the CPU fast path ([`fast`]) is `touchstone-fast`'s,
//! re-exported here under their old paths. Experiments (hold-out, CV, compare, robustness,
//! clustering) live a layer up, in `touchstone-eval`.
// Every dependency is used (checked here for normal dependencies; dev-dependencies by the tests).
#![cfg_attr(not(test), deny(unused_crate_dependencies))]
// Every public item is documented (the docs are the API reference: docs.rs, `cargo doc`).
#![deny(missing_docs)]

pub mod adapt;
pub mod artifact;
pub mod classical;
pub mod dec;
pub mod fit;
pub mod folder;
pub mod infer;
pub mod novelty;
pub mod train;

pub use touchstone_fast as fast;
pub use touchstone_nn::{batch, device, fusion, haptr, registry, spectro, stiffness, tcn};
pub use touchstone_nn::{training_turn, ModelError, Result};

pub use adapt::{adapt, AdaptOptions, Adapted};
pub use artifact::TrainedModel;
pub use classical::ClassicalModel;
pub use fit::{fit, FitOptions};
pub use folder::AnyModel;
pub use haptr::{Haptr, Haptr2, HaptrConfig, ModalityAttention};
pub use registry::{Classifier, ModelConfig, ModelName};
pub use train::{RunOptions, TrainConfig, TrainOutcome};
