//! The split the engine and training tests share: the data's train part (every fifth sample held
//! out for validation) and test part, standardised on train, at the data's longest length.

use touchstone_data::transform::Standardizer;
use touchstone_data::{Dataset, Partition};
use touchstone_models::batch::Prepared;
use touchstone_models::ModelName;

/// A model config sized from the data, with its prepared train / validation / test sets.
pub struct Setup {
    pub cfg: touchstone_models::ModelConfig,
    pub tr: Prepared,
    pub va: Prepared,
    pub te: Prepared,
}

/// `model` sized for `ds` (its longest series, channels, classes and modalities).
pub fn setup(ds: &Dataset, model: &str) -> Setup {
    let train = ds.subset(&ds.partition_indices(Partition::Train));
    let test = ds.subset(&ds.partition_indices(Partition::Test));
    let norm = Standardizer::fit(&train);
    let seq_len = ds.samples.iter().map(|s| s.signal.len()).max().unwrap();
    let (a, b): (Vec<usize>, Vec<usize>) = (0..train.len()).partition(|i| i % 5 != 0);
    let mods = ds.modalities.iter().map(|m| m.channels.clone()).collect();
    Setup {
        cfg: ModelName::parse(model).unwrap().config(seq_len, ds.n_channels(), ds.n_classes(), mods),
        tr: Prepared::new(&train.subset(&a), &norm, seq_len, None).unwrap(),
        va: Prepared::new(&train.subset(&b), &norm, seq_len, None).unwrap(),
        te: Prepared::new(&test, &norm, seq_len, None).unwrap(),
    }
}
