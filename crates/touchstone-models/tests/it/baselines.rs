//! TCN and CNN-RNN: they learn BasicMotions through the shared training loop, and padding at
//! the end of a sequence never changes their output (causal convolutions and masked pooling for
//! the TCN, the last real step's hidden state for the CNN-RNN).

use burn::tensor::{Bool, Tensor, TensorData};
use touchstone_data::{shared, Partition};
use touchstone_models::{fit, FitOptions};
use touchstone_models::{ModelName, TrainConfig};

#[test]
fn tcn_and_cnn_rnn_learn_basic_motions() {
    let _ = rayon::ThreadPoolBuilder::new().num_threads(1).build_global();
    let Some(d) = shared::data_dir() else { return };
    let ds = touchstone_data::load(&format!("ts:{}/BasicMotions", d.display())).unwrap();
    let train = ds.subset(&ds.partition_indices(Partition::Train));
    let test = ds.subset(&ds.partition_indices(Partition::Test));
    for (name, floor) in [("tcn-light", 0.8), ("cnn-rnn", 0.8)] {
        let opts = FitOptions {
            model: ModelName::parse(name).unwrap(),
            train: TrainConfig { epochs: 0, batch_size: 0, patience: 0, ..TrainConfig::default() },
            data_spec: "BasicMotions".into(),
            show_progress: false,
            latency_calls: 0,
            dropout: None,
            max_memory_gib: touchstone_models::fit::DEFAULT_MAX_MEMORY_GIB,
            exemplars: touchstone_models::adapt::DEFAULT_PER_CLASS,
            false_alarm_rate: touchstone_models::artifact::Novelty::DEFAULT_FALSE_ALARM_RATE,
            features: None,
        };
        let model = fit(&train, &opts, None).unwrap();
        let acc = model.evaluate(&test).unwrap().accuracy;
        println!("{name}: BasicMotions test accuracy {acc} ({} params)", model.params());
        assert!(acc >= floor, "{name}: accuracy {acc} below {floor}");
    }
}

#[test]
fn end_padding_does_not_change_the_output() {
    let device = touchstone_models::device::inference_device();
    for name in ["tcn-light", "tcn-base", "cnn-rnn"] {
        let net = ModelName::parse(name).unwrap().config(30, 3, 4, vec![]).init(&device);
        let (t_real, t_pad) = (20usize, 30usize);
        let real: Vec<f32> = (0..t_real * 3).map(|i| ((i * 13 % 7) as f32 - 3.0) / 2.0).collect();
        let mut padded = real.clone();
        padded.extend((0..(t_pad - t_real) * 3).map(|i| 100.0 + i as f32)); // garbage after the end
        let x_real = Tensor::<3>::from_data(TensorData::new(real, [1, t_real, 3]), &device);
        let x_pad = Tensor::<3>::from_data(TensorData::new(padded, [1, t_pad, 3]), &device);
        let mask: Vec<bool> = (0..t_pad).map(|t| t >= t_real).collect();
        let mask = Tensor::<2, Bool>::from_data(TensorData::new(mask, [1, t_pad]), &device);
        let a: Vec<f32> = net.forward(x_real, None).0.into_data().iter::<f32>().collect();
        let b: Vec<f32> = net.forward(x_pad, Some(mask)).0.into_data().iter::<f32>().collect();
        for (x, y) in a.iter().zip(&b) {
            assert!((x - y).abs() < 1e-4, "{name}: padding changed the logits: {a:?} vs {b:?}");
        }
    }
}
