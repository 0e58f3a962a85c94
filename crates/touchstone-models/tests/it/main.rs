//! Training, the engines, the baselines and the classical model folders on real data.
//!
//! One test binary per crate, with one module per suite: each binary links the whole stack, so
//! one binary instead of one per file saves the CI build a link and a round of generic code per
//! file. `cargo nextest` still runs every test in its own process.

mod baselines;
mod classical;
mod engines;
mod novelty;
mod setup;
mod training;
