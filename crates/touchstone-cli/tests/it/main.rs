//! The command line end to end: each module runs the `touchstone` binary on real data and reads what it wrote.
//!
//! One test binary per crate, with one module per suite: each binary links the whole stack, so
//! one binary instead of one per file saves the CI build a link and a round of generic code per
//! file. `cargo nextest` still runs every test in its own process.

mod adapt;
mod bench;
mod classical;
mod clustering;
mod common;
mod compare;
mod cv_scale_out;
mod export;
mod fusion;
mod novelty;
mod robustness_ablation;
mod ros2;
mod rosbag;
mod simulation;
mod slurm;
mod sweep;
mod train_eval_predict;
mod trust;
mod trust_second;
