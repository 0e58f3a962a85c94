//! Classical baselines behind the shared [`Fit`](touchstone_data::learn::Fit) /
//! [`Predict`](touchstone_data::learn::Predict) traits: KNN-DTW, ROCKET and MiniROCKET with a
//! cross-validated ridge classifier.

pub mod cluster;
pub mod dtw;
pub mod features;
pub mod minirocket;
pub mod ridge;
pub mod rocket;
pub mod tsne;
