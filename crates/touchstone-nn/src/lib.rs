//! Touchstone's networks as burn modules, with their configs and the model registry: the layer
//! both the fast CPU engine (`touchstone-fast`, which reads these modules' weights) and the
//! training loop and model folder (`touchstone-models`) build on.
//!
//! [`haptr`] holds the Haptic Transformer (HAPTR) and its successor with the Modality
//! Attention Layer (HAPTR2); [`fusion`] the multi-modal fusion models (Late, MoE, Mid, LMF), the only ones that read
//! modalities at their own rates and images; [`tcn`] the TCN and CNN-RNN; [`stiffness`] the
//! CNN / CNN-LSTM / CNN-BiLSTM regressors; [`spectro`] the spectrogram CNN; [`registry`] the
//! model table (names, families, sizes), their configs and [`registry::Classifier`], the one enum
//! over every network; [`batch`] a dataset turned into padded, standardised tensors;
//! [`device`] the backend choice.
// Every dependency is used (checked here for normal dependencies; dev-dependencies by the tests).
#![cfg_attr(not(test), deny(unused_crate_dependencies))]
// Every public item is documented (the docs are the API reference: docs.rs, `cargo doc`).
#![deny(missing_docs)]

pub mod batch;
pub mod device;
pub mod fusion;
pub mod haptr;
pub mod registry;
pub mod spectro;
pub mod stiffness;
pub mod tcn;
pub mod work;

pub use haptr::{Haptr, Haptr2, HaptrConfig, ModalityAttention};
pub use registry::{Classifier, ModelConfig, ModelName};

/// Errors of the models layer; data errors pass through with their file/line context.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// A data error, with its file/line context.
    #[error(transparent)]
    Data(#[from] touchstone_data::DataError),
    /// A model folder (or a file in it) that cannot be read, written or trusted.
    #[error("{path}: {msg}")]
    Artifact {
        /// The file or folder.
        path: std::path::PathBuf,
        /// What is wrong.
        msg: String,
    },
    /// Two things that must agree do not (shapes, channels, a manifest and its weights).
    #[error("{0}")]
    Mismatch(String),
    /// A refused request.
    #[error("{0}")]
    Invalid(String),
}

/// `Result` with [`ModelError`] as its default error.
pub type Result<T, E = ModelError> = std::result::Result<T, E>;

/// burn's backend RNG (initialisation, dropout) is per device and process-global: two
/// trainings interleaving their draws would make both irreproducible, so they take turns. One
/// lock for the whole process, whichever crate trains.
pub fn training_turn() -> std::sync::MutexGuard<'static, ()> {
    static TRAINING: std::sync::Mutex<()> = std::sync::Mutex::new(());
    TRAINING.lock().unwrap_or_else(|p| p.into_inner())
}
