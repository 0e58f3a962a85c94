//! A classical model saved and loaded predicts bit for bit what the freshly fitted one does, for
//! every classical method and target it learns (issue 33), and a state whose checksum was forged
//! over a damaged array is still refused, naming the tensor.

use touchstone_classic::method::CLASSICAL;
use touchstone_data::Signal;
use touchstone_models::classical::{ClassicalModel, STATE};
use touchstone_models::AnyModel;

fn load(spec: &str) -> Option<touchstone_data::Dataset> {
    let dir = touchstone_data::shared::data_dir()?;
    Some(touchstone_data::load(&format!("ts:{}/{spec}", dir.display())).unwrap())
}

fn bits(p: &[f32]) -> Vec<u32> {
    p.iter().map(|v| v.to_bits()).collect()
}

#[test]
fn saved_then_loaded_classical_models_predict_bit_for_bit_as_fitted() {
    let (Some(classes), Some(values)) = (load("BasicMotions"), load("Covid3Month")) else { return };
    let split = |ds: &touchstone_data::Dataset| {
        let (tr, te) = (ds.partition_indices(touchstone_data::Partition::Train), ds.partition_indices(touchstone_data::Partition::Test));
        (ds.subset(&tr), ds.subset(&te).samples.into_iter().map(|s| s.signal).collect::<Vec<Signal>>())
    };
    let dir = tempfile::tempdir().unwrap();
    for row in CLASSICAL {
        for (ds, learns) in [(&classes, row.classes), (&values, row.values)] {
            if !learns {
                continue;
            }
            let (train, test) = split(ds);
            let fresh = ClassicalModel::fit(&train, row.name, 7, "test").unwrap();
            let (a, b) = (dir.path().join(format!("{}-{}-a", row.name, ds.name)), dir.path().join(format!("{}-{}-b", row.name, ds.name)));
            fresh.save(&a).unwrap();
            let AnyModel::Classical(loaded) = AnyModel::load(&a).unwrap() else { panic!("{}: loaded as a deep model", row.name) };
            if fresh.is_regression() {
                let (f, l) = (fresh.predict_values(&test).unwrap(), loaded.predict_values(&test).unwrap());
                assert_eq!(f.iter().map(|v| v.to_bits()).collect::<Vec<_>>(), l.iter().map(|v| v.to_bits()).collect::<Vec<_>>(), "{}", row.name);
            } else {
                let (f, l) = (fresh.predict(&test).unwrap(), loaded.predict(&test).unwrap());
                for (i, (f, l)) in f.iter().zip(&l).enumerate() {
                    assert_eq!((f.class_index, bits(&f.probabilities)), (l.class_index, bits(&l.probabilities)), "{} sample {i}", row.name);
                }
            }
            // Loaded and saved again: the same bytes.
            loaded.save(&b).unwrap();
            for f in ["model.json", STATE] {
                assert_eq!(std::fs::read(a.join(f)).unwrap(), std::fs::read(b.join(f)).unwrap(), "{} {f}", row.name);
            }
        }
    }
}

#[test]
fn a_forged_checksum_over_a_damaged_array_is_refused_naming_the_tensor() {
    let Some(ds) = load("BasicMotions") else { return };
    let train = ds.subset(&ds.partition_indices(touchstone_data::Partition::Train));
    let dir = tempfile::tempdir().unwrap();
    let (mut manifest, _) = ClassicalModel::fit(&train, "rocket", 1, "test").unwrap().to_parts();
    let fitted = ClassicalModel::fit(&train, "rocket", 1, "test").unwrap().fitted;
    let mut state = fitted.state();
    // One kernel reads channel 6 of 6 (indices run 0..=5).
    let mut channels = state.usizes("rocket.channels").unwrap();
    channels[3] = 6;
    state.put_usize("rocket.channels", channels);
    let bytes = state.to_bytes();
    manifest.state_sha256 = touchstone_data::io::sha256_hex(&bytes);
    std::fs::write(dir.path().join(STATE), &bytes).unwrap();
    std::fs::write(dir.path().join("model.json"), serde_json::to_string(&manifest).unwrap()).unwrap();
    let e = AnyModel::load(dir.path()).err().unwrap().to_string();
    assert!(e.contains(STATE) && e.contains("tensor `rocket.channels`[3]: 6, expected 0 to 5"), "{e}");
}
