//! Touchstone's experiments and their reports, one layer above the models, the classical
//! baselines and the simulator.
//!
//! Every experiment has one shape ([`experiment::Experiment`]): an options struct (`Default`,
//! serde, clap's flags, documented fields) → `run` → a typed report, also written to its output
//! folder as JSON, Markdown and pictures: `train`, `eval`, `cv` ([`protocol`]),
//! [`ablation`], [`sim2real`], [`compare`], [`robustness`], `cluster` and `silhouette`
//! ([`clustering`]), `simulate gripper|terrain` ([`simulate`]), [`demo`];
//! [`experiment::EXPERIMENTS`] lists them for callers that speak JSON (the Python package).
//! [`evaluation`] is the one evaluation of the three task kinds (classes, real values, label
//! sets); [`methods`] the one registry of method names; [`plot`] draws every picture. Front
//! doors (the CLI, the Python package) parse their arguments into the options, call one
//! function and print. `bench` and `predict` measure and stream rather than report, and keep
//! options of their own.
// Every dependency is used (checked here for normal dependencies; dev-dependencies by the tests).
#![cfg_attr(not(test), deny(unused_crate_dependencies))]
// Every public item is documented (the docs are the API reference: docs.rs, `cargo doc`).
#![deny(missing_docs)]

pub mod ablation;
pub mod adapt;
pub mod bench;
pub mod clustering;
pub mod compare;
pub mod demo;
pub mod evaluation;
pub mod experiment;
mod input;
pub mod inspect;
pub mod methods;
pub mod plot;
pub mod predict;
pub mod protocol;
pub mod replay;
pub mod robustness;
pub mod sim2real;
pub mod simulate;
pub mod sweep;

pub use evaluation::{AnyCv, AnyEvaluation, CvReport, Evaluation, Scores};
pub use protocol::TrainOptions;
