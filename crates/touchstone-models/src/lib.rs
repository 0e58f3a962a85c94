//! Touchstone's neural models (burn) and their training.
//!
//! [`haptr`] holds the Haptic Transformer (HAPTR) and its successor with the Modality
//! Attention Layer (HAPTR2); [`fusion`] the multi-modal fusion models (Late, MoE, Mid, LMF),
//! the only ones that read modalities at their own rates and images; [`train`] the training loop; [`artifact`] the on-disk model
//! directory; [`mod@fit`] a model trained on a dataset; [`infer`] prediction and latency measurement;
//! [`fast`] the CPU fast path every prediction takes. Experiments (hold-out, CV, compare,
//! robustness, clustering) live a layer up, in `touchstone-eval`.

pub mod artifact;
pub mod batch;
pub mod dec;
pub mod device;
pub mod fast;
pub mod fit;
pub mod fusion;
pub mod haptr;
pub mod infer;
pub mod registry;
pub mod spectro;
pub mod stiffness;
pub mod tcn;
pub mod train;

pub use artifact::TrainedModel;
pub use fit::{fit, FitOptions};
pub use haptr::{Classifier, Haptr, Haptr2, HaptrConfig, ModalityAttention};
pub use registry::{ModelConfig, ModelName};
pub use train::{RunOptions, TrainConfig, TrainOutcome};

/// Errors of the models layer; data errors pass through with their file/line context.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error(transparent)]
    Data(#[from] touchstone_data::DataError),
    #[error("{path}: {msg}")]
    Artifact { path: std::path::PathBuf, msg: String },
    #[error("{0}")]
    Mismatch(String),
    #[error("{0}")]
    Invalid(String),
}

pub type Result<T, E = ModelError> = std::result::Result<T, E>;
