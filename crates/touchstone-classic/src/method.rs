//! The classical methods by name — the one table `compare`, `train --model` and the Python
//! estimators read — and a fitted one of any kind ([`Fitted`]), which a model folder stores as
//! a [`State`].

use crate::dtw::{KnnDtw, KnnDtwModel};
use crate::features::{FeatureClassifier, FeatureRegressor, HeadChoice};
use crate::minirocket::{self, MiniRocket};
use crate::rocket::{self, Rocket};
use crate::state::State;
use serde::{Deserialize, Serialize};
use touchstone_data::learn::{Fit, FitRegressor, Predict, PredictValue};
use touchstone_data::{DataError, Dataset, Result, Signal};

/// One classical method of the registry.
#[derive(Debug, Clone, Copy)]
pub struct ClassicalRow {
    /// The name `--model` / `--methods` take.
    pub name: &'static str,
    /// Learns class labels.
    pub classes: bool,
    /// Learns a real-valued target.
    pub values: bool,
    /// Draws something at random (so the seed matters).
    pub seeded: bool,
    /// One line for the help and the README's table.
    pub help: &'static str,
}

const fn row(name: &'static str, seeded: bool, help: &'static str) -> ClassicalRow {
    ClassicalRow { name, classes: true, values: true, seeded, help }
}

/// The classical methods, in the order help lists them.
pub const CLASSICAL: &[ClassicalRow] = &[
    row("rocket", true, "ROCKET, 10,000 random kernels over all channels, ridge (the softmax head above 10,000 series)"),
    row("rocket-per-channel", true, "ROCKET with each kernel on one channel"),
    row("minirocket", true, "MiniROCKET, ~10,000 features, ridge (the softmax head above 10,000 series)"),
    ClassicalRow {
        name: "minirocket-softmax",
        classes: true,
        values: false,
        seeded: true,
        help: "MiniROCKET with the softmax head trained by Adam at any size",
    },
    row("knn-dtw", false, "k = 3 nearest neighbours by DTW, full window"),
    row("1nn-dtw", false, "1 nearest neighbour by DTW, full window"),
    row("knn-dtw-band", false, "k = 3 nearest neighbours by DTW in a 10 % Sakoe-Chiba band"),
];

/// A classical method with its hyper-parameters (as `model.json` records them).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "family", rename_all = "kebab-case")]
pub enum ClassicalMethod {
    /// ROCKET (all channels or per channel).
    Rocket(Rocket),
    /// MiniROCKET.
    MiniRocket(MiniRocket),
    /// k nearest neighbours by DTW.
    KnnDtw(KnnDtw),
}

impl ClassicalMethod {
    /// The registry's method `name` with `seed`, or None for a name that is not classical.
    pub fn named(name: &str, seed: u64) -> Option<ClassicalMethod> {
        Some(match name {
            "rocket" => ClassicalMethod::Rocket(Rocket { seed, ..Rocket::default() }),
            "rocket-per-channel" => ClassicalMethod::Rocket(Rocket { seed, per_channel: true, ..Rocket::default() }),
            "minirocket" => ClassicalMethod::MiniRocket(MiniRocket { seed, ..MiniRocket::default() }),
            "minirocket-softmax" => ClassicalMethod::MiniRocket(MiniRocket { seed, head: HeadChoice::Softmax, ..MiniRocket::default() }),
            "knn-dtw" => ClassicalMethod::KnnDtw(KnnDtw::thesis()),
            "1nn-dtw" => ClassicalMethod::KnnDtw(KnnDtw { k: 1, band: None }),
            // k = 3 within a Sakoe-Chiba band of 10 % of the length.
            "knn-dtw-band" => ClassicalMethod::KnnDtw(KnnDtw { k: 3, band: Some(0.1) }),
            _ => return None,
        })
    }

    /// Fits a classifier on `train` (as given: standardising is the caller's).
    pub fn fit_classes(&self, train: &Dataset) -> Result<Fitted> {
        Ok(match self {
            ClassicalMethod::Rocket(m) => Fitted::RocketClasses(m.fit(train)?),
            ClassicalMethod::MiniRocket(m) => Fitted::MiniRocketClasses(m.fit(train)?),
            ClassicalMethod::KnnDtw(m) => Fitted::KnnDtw(m.fit(train)?),
        })
    }

    /// Fits a regressor on `train` (as given).
    pub fn fit_values(&self, train: &Dataset) -> Result<Fitted> {
        Ok(match self {
            ClassicalMethod::Rocket(m) => Fitted::RocketValues(m.fit_regressor(train)?),
            ClassicalMethod::MiniRocket(m) => Fitted::MiniRocketValues(m.fit_regressor(train)?),
            ClassicalMethod::KnnDtw(m) => Fitted::KnnDtw(m.fit_regressor(train)?),
        })
    }
}

/// A fitted classical model of any method and target kind.
pub enum Fitted {
    /// ROCKET features, a classification head.
    RocketClasses(FeatureClassifier<rocket::Transform>),
    /// ROCKET features, a regression head.
    RocketValues(FeatureRegressor<rocket::Transform>),
    /// MiniROCKET features, a classification head.
    MiniRocketClasses(FeatureClassifier<minirocket::Transform>),
    /// MiniROCKET features, a regression head.
    MiniRocketValues(FeatureRegressor<minirocket::Transform>),
    /// KNN-DTW (classes or values).
    KnnDtw(KnnDtwModel),
}

/// What a state file holds, and so how it is read back.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Target {
    /// Class labels.
    Classes,
    /// A real value.
    Values,
}

impl Fitted {
    /// Whether it predicts a real value.
    pub fn is_regression(&self) -> bool {
        match self {
            Fitted::RocketValues(_) | Fitted::MiniRocketValues(_) => true,
            Fitted::RocketClasses(_) | Fitted::MiniRocketClasses(_) => false,
            Fitted::KnnDtw(m) => m.is_regression(),
        }
    }

    /// Channels it was fitted on.
    pub fn n_channels(&self) -> usize {
        use crate::features::FeatureTransform;
        match self {
            Fitted::RocketClasses(m) => m.transform.n_channels(),
            Fitted::RocketValues(m) => m.transform.n_channels(),
            Fitted::MiniRocketClasses(m) => m.transform.n_channels(),
            Fitted::MiniRocketValues(m) => m.transform.n_channels(),
            Fitted::KnnDtw(m) => m.n_channels(),
        }
    }

    /// Classes it predicts (0 for a regressor).
    pub fn n_classes(&self) -> usize {
        match self {
            Fitted::RocketClasses(m) => m.n_classes,
            Fitted::MiniRocketClasses(m) => m.n_classes,
            Fitted::KnnDtw(m) => m.n_classes(),
            Fitted::RocketValues(_) | Fitted::MiniRocketValues(_) => 0,
        }
    }

    /// Its size in the method's own unit: random kernels (ROCKET), (dilation, kernel)
    /// combinations (MiniROCKET) or training series kept (KNN-DTW).
    pub fn n_kernels(&self) -> usize {
        match self {
            Fitted::RocketClasses(m) => m.transform.n_kernels(),
            Fitted::RocketValues(m) => m.transform.n_kernels(),
            Fitted::MiniRocketClasses(m) => m.transform.n_kernels(),
            Fitted::MiniRocketValues(m) => m.transform.n_kernels(),
            Fitted::KnnDtw(m) => m.n_series(),
        }
    }

    /// Features per series (0 for KNN-DTW, which compares series directly).
    pub fn n_features(&self) -> usize {
        use crate::features::FeatureTransform;
        match self {
            Fitted::RocketClasses(m) => m.transform.n_features(),
            Fitted::RocketValues(m) => m.transform.n_features(),
            Fitted::MiniRocketClasses(m) => m.transform.n_features(),
            Fitted::MiniRocketValues(m) => m.transform.n_features(),
            Fitted::KnnDtw(_) => 0,
        }
    }

    /// Each signal's class and probabilities (see `FeatureClassifier::predict_proba`).
    pub fn predict_proba(&self, signals: &[Signal]) -> Result<Vec<(usize, Vec<f32>)>> {
        match self {
            Fitted::RocketClasses(m) => m.predict_proba(signals),
            Fitted::MiniRocketClasses(m) => m.predict_proba(signals),
            Fitted::KnnDtw(m) if !m.is_regression() => m.predict_proba(signals),
            _ => Err(DataError::invalid("this model predicts a real value, not a class")),
        }
    }

    /// The state file's arrays.
    pub fn state(&self) -> State {
        let mut st = State::new();
        match self {
            Fitted::RocketClasses(m) => m.save(&mut st),
            Fitted::RocketValues(m) => m.save(&mut st),
            Fitted::MiniRocketClasses(m) => m.save(&mut st),
            Fitted::MiniRocketValues(m) => m.save(&mut st),
            Fitted::KnnDtw(m) => m.save(&mut st),
        }
        st
    }

    /// A model of `method` for `target` read from the arrays `state` wrote.
    pub fn from_state(method: &ClassicalMethod, target: Target, st: &State) -> Result<Fitted> {
        let fitted = match (method, target) {
            (ClassicalMethod::Rocket(_), Target::Classes) => Fitted::RocketClasses(FeatureClassifier::load(st)?),
            (ClassicalMethod::Rocket(_), Target::Values) => Fitted::RocketValues(FeatureRegressor::load(st)?),
            (ClassicalMethod::MiniRocket(_), Target::Classes) => Fitted::MiniRocketClasses(FeatureClassifier::load(st)?),
            (ClassicalMethod::MiniRocket(_), Target::Values) => Fitted::MiniRocketValues(FeatureRegressor::load(st)?),
            (ClassicalMethod::KnnDtw(_), _) => Fitted::KnnDtw(KnnDtwModel::load(st)?),
        };
        if fitted.is_regression() != (target == Target::Values) {
            let (want, got) = if target == Target::Values { ("a real target", "classes") } else { ("classes", "a real target") };
            return Err(DataError::invalid(format!("the state holds a model of {got}, expected one of {want}")));
        }
        Ok(fitted)
    }
}

impl Predict for Fitted {
    fn predict(&self, signals: &[Signal]) -> Result<Vec<usize>> {
        match self {
            Fitted::RocketClasses(m) => m.predict(signals),
            Fitted::MiniRocketClasses(m) => m.predict(signals),
            Fitted::KnnDtw(m) => Predict::predict(m, signals),
            _ => Err(DataError::invalid("this model predicts a real value, not a class")),
        }
    }
    fn n_params(&self) -> usize {
        match self {
            Fitted::RocketClasses(m) => Predict::n_params(m),
            Fitted::MiniRocketClasses(m) => Predict::n_params(m),
            Fitted::RocketValues(m) => PredictValue::n_params(m),
            Fitted::MiniRocketValues(m) => PredictValue::n_params(m),
            Fitted::KnnDtw(m) => Predict::n_params(m),
        }
    }
}

impl PredictValue for Fitted {
    fn predict_values(&self, signals: &[Signal]) -> Result<Vec<f64>> {
        match self {
            Fitted::RocketValues(m) => m.predict_values(signals),
            Fitted::MiniRocketValues(m) => m.predict_values(signals),
            Fitted::KnnDtw(m) => m.predict_values(signals),
            _ => Err(DataError::invalid("this model predicts classes, not a real value")),
        }
    }
    fn n_params(&self) -> usize {
        Predict::n_params(self)
    }
}
