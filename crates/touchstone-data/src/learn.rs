//! The two small traits every classifier shares (after linfa): a hyper-parameter value that
//! `Fit`s a training set and returns a fitted model, and a fitted model that `Predict`s classes.
//! Deep models (HAPTR, TCN, ...) and classical ones (ROCKET, KNN-DTW) meet here, so `compare`
//! can treat them alike.

use crate::dataset::{Dataset, Signal};
use crate::error::Result;

pub trait Fit {
    type Model: Predict;
    /// Learns from `train` (a classification dataset); the test data is never seen here.
    fn fit(&self, train: &Dataset) -> Result<Self::Model>;
}

pub trait Predict {
    /// One class index (into the training set's class list) per signal.
    fn predict(&self, signals: &[Signal]) -> Result<Vec<usize>>;
    /// Learned parameters (weights, or stored training values for instance-based methods).
    fn n_params(&self) -> usize;
}
