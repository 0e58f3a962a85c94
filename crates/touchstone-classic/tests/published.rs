//! The classical baselines against published figures on the real UCR/UEA sets in
//! ../shared/data (default train/test splits; tsc_bakeoff_2023 values from the data README).

use touchstone_classic::dtw::KnnDtw;
use touchstone_classic::minirocket::MiniRocket;
use touchstone_classic::rocket::Rocket;
use touchstone_data::learn::{Fit, FitRegressor, Predict, PredictValue};
use touchstone_data::{Dataset, Partition, Signal};

fn split(name: &str) -> Option<(Dataset, Dataset)> {
    let dir = touchstone_data::shared::data_dir()?;
    let ds = touchstone_data::load(&format!("ts:{}", dir.join(name).display())).unwrap();
    Some((ds.subset(&ds.partition_indices(Partition::Train)), ds.subset(&ds.partition_indices(Partition::Test))))
}

fn accuracy(model: &impl Predict, test: &Dataset) -> f64 {
    let signals: Vec<Signal> = test.samples.iter().map(|s| s.signal.clone()).collect();
    let pred = model.predict(&signals).unwrap();
    let truth = test.labels().unwrap();
    pred.iter().zip(&truth).filter(|(p, t)| p == t).count() as f64 / truth.len() as f64
}

const UCR: [&str; 4] = ["ArrowHead", "GunPoint", "ItalyPowerDemand", "OSULeaf"];

#[test]
fn one_nn_dtw_reproduces_the_published_accuracies_to_three_decimals() {
    let published = [0.703, 0.907, 0.950, 0.591];
    for (name, want) in UCR.iter().zip(published) {
        let Some((train, test)) = split(name) else { return };
        let acc = accuracy(&KnnDtw { k: 1, band: None }.fit(&train).unwrap(), &test);
        println!("{name}: 1-NN DTW {acc:.4} (published {want})");
        assert_eq!((acc * 1000.0).round() / 1000.0, want, "{name}: 1-NN DTW {acc}");
    }
    let Some((train, test)) = split("BasicMotions") else { return };
    let acc = accuracy(&KnnDtw { k: 1, band: None }.fit(&train).unwrap(), &test);
    assert_eq!(acc, 0.975, "BasicMotions 1-NN DTW_D");
}

#[test]
fn rocket_and_minirocket_land_near_the_published_default_split_values() {
    let rocket_pub = [0.8229, 1.0000, 0.9699, 0.9421];
    let mini_pub = [0.8629, 0.9933, 0.9631, 0.9587];
    for (i, name) in UCR.iter().enumerate() {
        let Some((train, test)) = split(name) else { return };
        // ROCKET is random: the mean of 5 seeds.
        let rocket: f64 = (0..5).map(|seed| accuracy(&Rocket { seed, ..Rocket::default() }.fit(&train).unwrap(), &test)).sum::<f64>() / 5.0;
        let mini = accuracy(&MiniRocket::default().fit(&train).unwrap(), &test);
        println!("{name}: ROCKET {rocket:.4} (published {}), MiniROCKET {mini:.4} (published {})", rocket_pub[i], mini_pub[i]);
        assert!((rocket - rocket_pub[i]).abs() <= 0.03, "{name}: ROCKET {rocket} vs {}", rocket_pub[i]);
        assert!((mini - mini_pub[i]).abs() <= 0.03, "{name}: MiniROCKET {mini} vs {}", mini_pub[i]);
    }
}

#[test]
fn basic_motions_rocket_and_minirocket_reach_the_floor() {
    let Some((train, test)) = split("BasicMotions") else { return };
    let rocket = accuracy(&Rocket::default().fit(&train).unwrap(), &test);
    let mini = accuracy(&MiniRocket::default().fit(&train).unwrap(), &test);
    let per_channel = accuracy(&Rocket { per_channel: true, ..Rocket::default() }.fit(&train).unwrap(), &test);
    println!("BasicMotions: ROCKET {rocket}, per-channel {per_channel}, MiniROCKET {mini}");
    assert!(rocket >= 0.975 && mini >= 0.975, "ROCKET {rocket}, MiniROCKET {mini}");
    assert!(per_channel >= 0.95, "per-channel ROCKET {per_channel}");
}

fn rmse(model: &impl PredictValue, test: &Dataset) -> f64 {
    let signals: Vec<Signal> = test.samples.iter().map(|s| s.signal.clone()).collect();
    let pred = model.predict_values(&signals).unwrap();
    let truth = test.real_targets().unwrap();
    (pred.iter().zip(&truth).map(|(p, t)| (p - t).powi(2)).sum::<f64>() / truth.len() as f64).sqrt()
}

#[test]
fn regression_on_covid3month_lands_near_the_published_rmse() {
    // tsml-eval TSER archive, default split: ROCKET 0.0389, 1NN-DTW 0.0522; the training mean 0.0447.
    let Some((train, test)) = split("Covid3Month") else { return };
    let rocket: Vec<f64> = (0..3).map(|seed| rmse(&Rocket { seed, ..Rocket::default() }.fit_regressor(&train).unwrap(), &test)).collect();
    let mean = rocket.iter().sum::<f64>() / 3.0;
    let dtw = rmse(&KnnDtw { k: 1, band: None }.fit_regressor(&train).unwrap(), &test);
    println!("Covid3Month: ROCKET RMSE {rocket:?} (mean {mean:.4}, published 0.0389), 1-NN DTW {dtw:.4} (published 0.0522)");
    assert!((mean - 0.0389).abs() < 0.004, "ROCKET RMSE {mean}");
    assert!(mean < 0.0447, "ROCKET must beat predicting the mean");
    assert!((dtw - 0.0522).abs() < 0.004, "1-NN DTW RMSE {dtw}");
}
