//! Classical baselines behind the shared [`Fit`](touchstone_data::learn::Fit) /
//! [`Predict`](touchstone_data::learn::Predict) traits: KNN-DTW, ROCKET and MiniROCKET with a
//! cross-validated ridge classifier, or the softmax head trained by Adam for large sets.
// Every dependency is used (checked here for normal dependencies; dev-dependencies by the tests).
#![cfg_attr(not(test), deny(unused_crate_dependencies))]
// Every public item is documented (the docs are the API reference: docs.rs, `cargo doc`).
#![deny(missing_docs)]

pub mod cluster;
pub mod dtw;
pub mod features;
pub mod logistic;
pub mod method;
pub mod minirocket;
pub mod ridge;
pub mod rocket;
pub mod state;
pub mod tsne;
