//! The two small traits every classifier shares (after linfa): a hyper-parameter value that
//! `Fit`s a training set and returns a fitted model, and a fitted model that `Predict`s classes.
//! Deep models (HAPTR, TCN, ...) and classical ones (ROCKET, KNN-DTW) meet here, so `compare`
//! can treat them alike.

use crate::dataset::{Dataset, Signal};
use crate::error::Result;
use crate::transform::Standardizer;

/// A classification method's hyper-parameters: fitting them to a training set gives a model.
pub trait Fit {
    /// What fitting returns.
    type Model: Predict;
    /// Learns from `train` (a classification dataset); the test data is never seen here.
    fn fit(&self, train: &Dataset) -> Result<Self::Model>;
}

/// A fitted classifier.
pub trait Predict {
    /// One class index (into the training set's class list) per signal.
    fn predict(&self, signals: &[Signal]) -> Result<Vec<usize>>;
    /// Learned parameters (weights, or stored training values for instance-based methods).
    fn n_params(&self) -> usize;
}

/// The regression twins of [`Fit`] / [`Predict`]: a method that learns a real-valued target,
/// and a fitted model that predicts it (in the target's units).
pub trait FitRegressor {
    /// What fitting returns.
    type Model: PredictValue;
    /// Learns from `train` (a regression dataset); the test data is never seen here.
    fn fit_regressor(&self, train: &Dataset) -> Result<Self::Model>;
}

/// A fitted regressor.
pub trait PredictValue {
    /// One predicted value per signal, in the target's units.
    fn predict_values(&self, signals: &[Signal]) -> Result<Vec<f64>>;
    /// Learned parameters (weights, or stored training values for instance-based methods).
    fn n_params(&self) -> usize;
}

/// Fits the inner method on inputs standardised per channel with the training split's mean and
/// SD, as the deep models' pipeline does, so every method in a comparison sees the same inputs
/// (distance-based methods such as DTW would otherwise be ruled by the widest-ranging channel).
#[derive(Debug, Clone, Copy)]
pub struct StandardiseFirst<F>(pub F);

/// A fitted model with the per-channel standardiser of its training split in front.
pub struct Standardised<M> {
    /// The training split's per-channel mean and SD.
    pub scaler: Standardizer,
    /// The model fitted on standardised inputs.
    pub model: M,
}

impl<F: Fit> Fit for StandardiseFirst<F> {
    type Model = Standardised<F::Model>;
    fn fit(&self, train: &Dataset) -> Result<Self::Model> {
        let scaler = Standardizer::fit(train);
        let model = self.0.fit(&scaler.apply_dataset(train)?)?;
        Ok(Standardised { scaler, model })
    }
}

impl<F: FitRegressor> FitRegressor for StandardiseFirst<F> {
    type Model = Standardised<F::Model>;
    fn fit_regressor(&self, train: &Dataset) -> Result<Self::Model> {
        let scaler = Standardizer::fit(train);
        let model = self.0.fit_regressor(&scaler.apply_dataset(train)?)?;
        Ok(Standardised { scaler, model })
    }
}

impl<M: PredictValue> PredictValue for Standardised<M> {
    fn predict_values(&self, signals: &[Signal]) -> Result<Vec<f64>> {
        let scaled = signals.iter().map(|s| self.scaler.apply(s)).collect::<Result<Vec<_>>>()?;
        self.model.predict_values(&scaled)
    }
    fn n_params(&self) -> usize {
        self.model.n_params() + 2 * self.scaler.mean.len()
    }
}

impl<M: Predict> Predict for Standardised<M> {
    fn predict(&self, signals: &[Signal]) -> Result<Vec<usize>> {
        let scaled = signals.iter().map(|s| self.scaler.apply(s)).collect::<Result<Vec<_>>>()?;
        self.model.predict(&scaled)
    }
    fn n_params(&self) -> usize {
        self.model.n_params() + 2 * self.scaler.mean.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::{Sample, Target, TaskKind};

    /// Nearest neighbour under Euclidean distance: sensitive to channel scale.
    struct OneNn;
    struct OneNnModel(Vec<(Signal, usize)>);
    impl Fit for OneNn {
        type Model = OneNnModel;
        fn fit(&self, train: &Dataset) -> Result<OneNnModel> {
            Ok(OneNnModel(train.samples.iter().map(|s| (s.signal.clone(), s.target.class().unwrap())).collect()))
        }
    }
    impl Predict for OneNnModel {
        fn predict(&self, signals: &[Signal]) -> Result<Vec<usize>> {
            let d = |a: &Signal, b: &Signal| a.data.iter().zip(&b.data).map(|(x, y)| (x - y) * (x - y)).sum::<f32>();
            Ok(signals.iter().map(|q| self.0.iter().min_by(|a, b| d(q, &a.0).total_cmp(&d(q, &b.0))).unwrap().1).collect())
        }
        fn n_params(&self) -> usize {
            0
        }
    }

    #[test]
    fn standardising_first_lets_a_narrow_channel_decide() {
        // Channel 0 spans ±100 and only loosely follows the class; channel 1 spans 0.1 and gives it.
        let sample = |wide: f32, narrow: f32, class: usize| Sample {
            signal: Signal::new(vec![wide, narrow], 2),
            target: Target::Class(class),
            group: None,
            partition: None,
            streams: Vec::new(),
        };
        let train = Dataset {
            name: "t".into(),
            samples: vec![sample(-100.0, 0.0, 0), sample(100.0, 0.1, 1), sample(-20.0, 0.1, 1), sample(20.0, 0.0, 0)],
            channel_names: vec!["wide".into(), "narrow".into()],
            modalities: vec![],
            class_names: vec!["a".into(), "b".into()],
            task: TaskKind::Classification,
            streams: Vec::new(),
            rate_hz: None,
        };
        let query = [Signal::new(vec![-90.0, 0.1], 2), Signal::new(vec![90.0, 0.0], 2)];
        // Raw, the wide channel picks the neighbour (wrong classes); standardised, the narrow one.
        assert_eq!(OneNn.fit(&train).unwrap().predict(&query).unwrap(), vec![0, 1]);
        let m = StandardiseFirst(OneNn).fit(&train).unwrap();
        assert_eq!(m.predict(&query).unwrap(), vec![1, 0]);
        // A wrong channel count is an error, not a silent answer.
        assert!(m.predict(&[Signal::new(vec![1.0], 1)]).is_err());
    }
}
