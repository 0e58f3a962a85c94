//! Touchstone's data layer: haptic datasets, their file formats, transforms, splits and metrics.
//!
//! Data flows one way: a [`spec::DataSpec`] names a file and a format, a loader in [`formats`]
//! turns it into a [`Dataset`], [`transform`] standardises and crops it, [`split`] divides it
//! without leakage, and [`metrics`] judge predictions ([`timing`] times them). Reports and
//! pictures are written a layer up, in `touchstone-eval`.
// Every dependency is used (checked here for normal dependencies; dev-dependencies by the tests).
#![cfg_attr(not(test), deny(unused_crate_dependencies))]
// Every public item is documented (the docs are the API reference: docs.rs, `cargo doc`).
#![deny(missing_docs)]

pub mod clustering;
pub mod dataset;
pub mod degrade;
/// The error type every loader and transform returns: it names the file, line or field.
pub mod error;
pub mod features;
pub mod formats;
pub mod io;
pub mod learn;
pub mod metrics;
pub mod signature;
pub mod spec;
pub mod split;
pub mod timing;
pub mod transform;

pub use dataset::{Dataset, ImageShape, Modality, Partition, Sample, Signal, Stream, Target, TaskKind};
pub use error::{DataError, Result};
pub use formats::{load, load_spec};
pub use spec::DataSpec;

/// A line of progress or a warning on stderr. Unlike `eprintln!` it never panics: a closed
/// stderr (`touchstone train ... 2>&1 | head -2`) must not kill a training run.
#[macro_export]
macro_rules! note {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        if $crate::notes_enabled() {
            let _ = writeln!(std::io::stderr(), $($arg)*);
        }
    }};
}

static NOTES: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(true);

/// Turns [`note!`] lines on or off for the whole process (on by default; the Python package
/// turns them off unless an estimator is `verbose`, as a library should be quiet).
pub fn set_notes(enabled: bool) {
    NOTES.store(enabled, std::sync::atomic::Ordering::Relaxed);
}

/// Whether [`note!`] lines are printed.
pub fn notes_enabled() -> bool {
    NOTES.load(std::sync::atomic::Ordering::Relaxed)
}

/// Where the shared real datasets live, for tests and benchmarks.
pub mod shared {
    use std::path::PathBuf;

    /// `../shared/data` relative to the workspace (or `$TOUCHSTONE_SHARED_DATA`). In CI
    /// (`CI` set) a missing folder is a hard failure; elsewhere callers skip with a notice.
    pub fn data_dir() -> Option<PathBuf> {
        let p = std::env::var_os("TOUCHSTONE_SHARED_DATA")
            .map(PathBuf::from)
            .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data"));
        if p.join("README.md").exists() {
            return Some(p);
        }
        if std::env::var_os("CI").is_some() {
            panic!("shared datasets not found at {} (CI must have ../shared beside the checkout)", p.display());
        }
        eprintln!("NOTICE: skipping: shared datasets not found at {}", p.display());
        None
    }
}
