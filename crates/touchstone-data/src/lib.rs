//! Touchstone's data layer: haptic datasets, their file formats, transforms, splits and metrics.
//!
//! Data flows one way: a [`spec::DataSpec`] names a file and a format, a loader in [`formats`]
//! turns it into a [`Dataset`], [`transform`] standardises and crops it, [`split`] divides it
//! without leakage, and [`metrics`] / [`report`] judge predictions.

pub mod dataset;
pub mod error;
pub mod formats;
pub mod io;
pub mod metrics;
pub mod plot;
pub mod spec;
pub mod split;
pub mod transform;

pub use dataset::{Dataset, Modality, Partition, Sample, Signal, Target, TaskKind};
pub use error::{DataError, Result};
pub use spec::DataSpec;
