//! Touchstone's experiments and their reports, one layer above the models, the classical
//! baselines and the simulator.
//!
//! Each experiment is one public function that takes a typed, serialisable options struct and
//! returns a typed report (also written to its output folder as JSON, Markdown and pictures):
//! [`protocol::train`], [`protocol::eval`], [`protocol::cross_validate`], [`compare::run`],
//! [`ablation::ablation`], [`sim2real::sim2real`], [`robustness::run`],
//! [`clustering::benchmark`], [`bench::bench`], [`demo::run`]. [`evaluation`] is the one
//! evaluation of the three task kinds (classes, real values, label sets); [`methods`] the one
//! registry of method names; [`plot`] draws every picture. Front doors (the CLI, the Python
//! package) parse their arguments into the options, call one function and print.
// Every dependency is used (checked here for normal dependencies; dev-dependencies by the tests).
#![cfg_attr(not(test), deny(unused_crate_dependencies))]

pub mod ablation;
pub mod bench;
pub mod clustering;
pub mod compare;
pub mod demo;
pub mod evaluation;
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

pub use evaluation::{AnyCv, AnyEvaluation, CvReport, Evaluation, Scores};
pub use protocol::TrainOptions;
