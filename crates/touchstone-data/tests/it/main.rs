//! The loaders, formats and transforms on real recordings and on damaged input.
//!
//! One test binary per crate, with one module per suite: each binary links the whole stack, so
//! one binary instead of one per file saves the CI build a link and a round of generic code per
//! file. `cargo nextest` still runs every test in its own process.

mod bad_input;
mod mutants;
mod real_data;
mod rosbag;
mod trust_inputs;
mod vulpi_layout;
