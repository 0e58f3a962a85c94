//! A trained model folder as one ONNX graph that takes raw rows, as `touchstone predict` does:
//! the standardiser is the graph's first two nodes, so a caller feeds sensor values and reads
//! class probabilities (or the value in the target's units).

use crate::graph::{Attr, Dim, Graph};
use crate::layers::{batch_norm, conv1d, conv2d, gelu, layer_norm, linear, lstm, reshape, transpose};
use burn::nn::activation::Activation;
use burn::nn::transformer::TransformerEncoder;
use onnx_protobuf::{Message, ModelProto, OperatorSetIdProto, StringStringEntryProto};
use touchstone_models::artifact::FeatureInput;
use touchstone_models::fusion::{Fusion, FusionHead, ImageEncoder, ModalityEncoder, SeriesEncoder, StaticEncoder};
use touchstone_models::haptr::{Haptr, Haptr2};
use touchstone_models::spectro::SpectrogramCnn;
use touchstone_models::stiffness::{ConvRegressor, Recurrence};
use touchstone_models::tcn::{CnnRnn, Recurrent, Tcn};
use touchstone_models::{Classifier, TrainedModel};

/// The operator set the graphs use: 17 has `LayerNormalization` and is read by every current
/// runtime (ONNX Runtime ≥ 1.13, TensorRT ≥ 8.6, OpenVINO ≥ 2022.3).
pub const OPSET: i64 = 17;
/// The IR version that goes with opset 17 (ONNX 1.13).
const IR_VERSION: i64 = 8;

/// The batch dimension of the exported graph.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Batch {
    /// Exactly one sample per call (`--batch 1`): the shape some embedded runtimes need.
    One,
    /// Any number of samples (`--batch dynamic`): a symbolic `batch` dimension.
    Dynamic,
}

impl Batch {
    /// `1` or `dynamic`, or an error naming the flag.
    pub fn parse(s: &str) -> Result<Batch, String> {
        match s {
            "1" => Ok(Batch::One),
            "dynamic" => Ok(Batch::Dynamic),
            other => Err(format!("--batch `{other}`: expected 1 or dynamic")),
        }
    }

    pub(crate) fn dim(self) -> Dim {
        match self {
            Batch::One => Dim::Fixed(1),
            Batch::Dynamic => Dim::Named("batch"),
        }
    }
}

/// What an exported graph reads and writes, also written into its `metadata_props`.
#[derive(Debug, Clone, serde::Serialize)]
pub struct OnnxSummary {
    /// The contract model name (`haptr2-light`, ...).
    pub model: String,
    /// The operator set.
    pub opset: i64,
    /// The graph inputs: name and shape (`batch` is symbolic with `--batch dynamic`).
    pub inputs: Vec<(String, Vec<String>)>,
    /// The graph outputs: name and shape.
    pub outputs: Vec<(String, Vec<String>)>,
    /// The raw channels of the input's last axis, in order.
    pub channel_names: Vec<String>,
    /// Each graph input's raw channels, in the order of its last axis (`signal`: all of
    /// `channel_names`; a fusion model: one input per modality, named after it).
    pub input_channels: Vec<(String, Vec<String>)>,
    /// The classes of `probabilities`, in order (empty for a regressor).
    pub class_names: Vec<String>,
    /// The feature front-end inside the graph (`--features`), described; `None` without one.
    pub front_end: Option<String>,
    /// Exported graph size in bytes.
    pub bytes: usize,
}

impl OnnxSummary {
    /// The summary of a graph with these inputs and outputs (its size set by [`encode`]).
    pub(crate) fn new(
        model: &str,
        (inputs, outputs): (&[(String, Vec<Dim>)], &[(String, Vec<Dim>)]),
        channel_names: Vec<String>,
        input_channels: Vec<(String, Vec<String>)>,
        class_names: Vec<String>,
        front_end: Option<String>,
    ) -> OnnxSummary {
        let text = |v: &[(String, Vec<Dim>)]| v.iter().map(|(n, d)| (n.clone(), shape_text(d))).collect();
        OnnxSummary {
            model: model.to_string(),
            opset: OPSET,
            inputs: text(inputs),
            outputs: text(outputs),
            channel_names,
            input_channels,
            class_names,
            front_end,
            bytes: 0,
        }
    }
}

fn shape_text(dims: &[Dim]) -> Vec<String> {
    dims.iter()
        .map(|d| match d {
            Dim::Fixed(n) => n.to_string(),
            Dim::Named(s) => s.to_string(),
        })
        .collect()
}

/// The ONNX bytes of `model` and what they hold (refused in one line when a layer has no exact
/// ONNX form).
pub fn onnx_model(model: &TrainedModel, batch: Batch) -> Result<(Vec<u8>, OnnxSummary), String> {
    let m = &model.manifest;
    let name = m.model.as_str();
    let refuse = |why: &str| Err(format!("export --format onnx: {name}: {why}"));

    // Raw steps and channels in; the network's steps after the front-end.
    let (t_raw, c_raw) = (model.seq_len(), m.channel_names.len());
    let (t, c) = model.net_input();
    let mut g = Graph::default();
    let features = match &m.features {
        Some(f) => {
            let (spectra, frames) = spectrogram(&mut g, "signal", f, &m.channel_names)?;
            if frames != t {
                return refuse(&format!("the front-end makes {frames} frames of {t_raw} raw steps, the network reads {t}"));
            }
            spectra
        }
        None => "signal".to_string(),
    };
    // The standardiser, as predict applies it: (v - mean) / sd per channel, in f32.
    let mean = g.floats("channel_mean", &[c], m.standardizer.mean.clone());
    let sd = g.floats("channel_sd", &[c], m.standardizer.std.clone());
    let centred = g.op("Sub", &[&features, &mean], vec![]);
    let x = g.op("Div", &[&centred, &sd], vec![]);
    let b = batch.dim();
    let mut outputs = Vec::new();
    let logits = match &model.net {
        Classifier::Haptr(h) => haptr(&mut g, &x, h, t)?,
        Classifier::Haptr2(h) => {
            let (logits, n_mod) = haptr2(&mut g, &x, h, t)?;
            outputs.push(("modality_weights".to_string(), vec![b.clone(), Dim::Fixed(t), Dim::Fixed(n_mod)]));
            logits
        }
        Classifier::Conv(r) => conv_regressor(&mut g, &x, r, t)?,
        Classifier::Tcn(n) => tcn(&mut g, &x, n, t),
        Classifier::CnnRnn(n) => cnn_rnn(&mut g, &x, n, t)?,
        Classifier::SpectrogramCnn(n) => spectrogram_cnn(&mut g, &x, n, t),
        // One input per modality: a graph of its own.
        Classifier::Fusion(f) => return fusion_model(model, f, batch),
    };
    let mut head = head_outputs(&mut g, &logits, m, &b);
    head.append(&mut outputs);
    let outputs = head;
    let inputs = vec![("signal".to_string(), vec![b, Dim::Fixed(t_raw), Dim::Fixed(c_raw)])];
    let graph = g.finish(name, &inputs, &outputs);
    let class_names = if m.target_scale.is_some() { Vec::new() } else { m.class_names.clone() };
    let mut summary = OnnxSummary::new(
        name,
        (&inputs, &outputs),
        m.channel_names.clone(),
        vec![("signal".to_string(), m.channel_names.clone())],
        class_names,
        m.features.as_ref().map(|f| f.front_end.describe()),
    );
    let doc = format!(
        "{name}: input `signal` holds raw rows (the standardiser{} is inside the graph), exactly {t_raw} steps of {c_raw} channels; \
         a shorter recording is padded by the caller with each channel's training mean",
        if m.features.is_some() { " and the feature front-end" } else { "" }
    );
    let mut extra = novelty_metadata(m);
    if let Some(f) = &m.features {
        // The front-end's parameters as model.json holds them, and the standardiser's channels
        // (the front-end's outputs, which `channel_names` are not).
        extra.push(("touchstone.front_end", crate::json(&f.front_end)));
        if let Ok(layout) = f.front_end.layout(&m.channel_names, &[]) {
            extra.push(("touchstone.feature_names", crate::json(&layout.channel_names)));
        }
    }
    let standardizer = (&m.standardizer, t_raw, m.data_spec.as_str());
    let bytes = encode(graph, &mut summary, doc, standardizer, extra)?;
    Ok((bytes, summary))
}

/// The graph's outputs from the network's `logits`: `value` in the target's units for a
/// regressor (the standard-unit output scaled back), else `probabilities`: the softmax, or a
/// multi-label model's per-label sigmoids. A single-label classifier also gives `novelty`
/// `[batch]`, the energy of its logits (−log Σ exp), `predict`'s `energy`: a sample is `unknown`
/// above the calibration's threshold (`touchstone.novelty` in the metadata), or, for a model
/// whose score is the exemplar memory's (`memory-lof`; `energy+memory` before it: the graph
/// holds no memory), above its `memory.energy_threshold`.
fn head_outputs(g: &mut Graph, logits: &str, m: &touchstone_models::artifact::Manifest, b: &Dim) -> Vec<(String, Vec<Dim>)> {
    match m.target_scale {
        Some(scale) => {
            let sd = g.scalar("target_sd", scale.sd as f32);
            let mean = g.scalar("target_mean", scale.mean as f32);
            let scaled = g.op("Mul", &[logits, &sd], vec![]);
            g.op_named("Add", &[&scaled, &mean], vec![], "value");
            vec![("value".to_string(), vec![b.clone(), Dim::Fixed(1)])]
        }
        // Several labels per sample: one sigmoid per label, as predict gives them.
        None if m.multi_label => {
            g.op_named("Sigmoid", &[logits], vec![], "probabilities");
            vec![("probabilities".to_string(), vec![b.clone(), Dim::Fixed(m.class_names.len())])]
        }
        None => {
            g.op_named("Softmax", &[logits], vec![Attr::Int("axis", -1)], "probabilities");
            let lse = g.op("ReduceLogSumExp", &[logits], vec![Attr::Ints("axes", vec![1]), Attr::Int("keepdims", 0)]);
            g.op_named("Neg", &[&lse], vec![], "novelty");
            vec![("probabilities".to_string(), vec![b.clone(), Dim::Fixed(m.class_names.len())]), ("novelty".to_string(), vec![b.clone()])]
        }
    }
}

/// The metadata entries every deep graph adds: the novelty calibration, when the model has one.
fn novelty_metadata(m: &touchstone_models::artifact::Manifest) -> Vec<(&'static str, String)> {
    m.novelty.iter().map(|n| ("touchstone.novelty", crate::json(n))).collect()
}

/// A fusion model with one input per modality (its raw channels, named after it), each
/// standardised with its channels' statistics and read by its encoder, then the fusion head.
/// Outputs `probabilities`, and `modality_weights` `[batch, 1, M]` (the gate) for MoE.
fn fusion_model(model: &TrainedModel, f: &Fusion, batch: Batch) -> Result<(Vec<u8>, OnnxSummary), String> {
    let m = &model.manifest;
    let name = m.model.as_str();
    let t = model.seq_len();
    let b = batch.dim();
    let mut g = Graph::default();
    let mut inputs = Vec::new();
    let mut input_channels = Vec::new();
    let mut latents = Vec::new();
    for (i, (enc, chans)) in f.encoders.iter().zip(&f.channels).enumerate() {
        let input = m.modalities.iter().find(|md| &md.channels == chans).map(|md| md.name.clone()).unwrap_or_else(|| {
            if f.channels.len() == 1 {
                "signal".to_string()
            } else {
                format!("modality{i}")
            }
        });
        let pick = |v: &[f32]| chans.iter().map(|&c| v[c]).collect::<Vec<_>>();
        let x = standardised(&mut g, &input, pick(&m.standardizer.mean), pick(&m.standardizer.std));
        latents.push(match enc {
            ModalityEncoder::Series(e) => series_encoder(&mut g, &x, e, t, None)?,
            ModalityEncoder::Static(e) => static_encoder(&mut g, &x, e, t * chans.len()),
            ModalityEncoder::Image(e) => image_encoder(&mut g, &x, e),
        });
        inputs.push((input.clone(), vec![b.clone(), Dim::Fixed(t), Dim::Fixed(chans.len())]));
        input_channels.push((input, chans.iter().map(|&c| m.channel_names[c].clone()).collect()));
    }
    // The modalities at their own rates: one input each, `[batch, steps, channels]`; a series
    // also takes `NAME_steps` (int64 `[batch]`), its real steps, the rest of the input being
    // padding the graph ignores (predict pads a shorter recording so).
    for (enc, st) in f.encoders[f.channels.len()..].iter().zip(&m.streams) {
        let input = st.stream.name.clone();
        let (steps, c_s) = (st.seq_len, st.stream.channel_names.len());
        let x = standardised(&mut g, &input, st.standardizer.mean.clone(), st.standardizer.std.clone());
        latents.push(match enc {
            ModalityEncoder::Series(e) => {
                let real = format!("{input}_steps");
                g.int64_input(&real);
                inputs.push((real.clone(), vec![b.clone()]));
                series_encoder(&mut g, &x, e, steps, Some(&real))?
            }
            ModalityEncoder::Static(e) => static_encoder(&mut g, &x, e, steps * c_s),
            ModalityEncoder::Image(e) => image_encoder(&mut g, &x, e),
        });
        inputs.push((input.clone(), vec![b.clone(), Dim::Fixed(steps), Dim::Fixed(c_s)]));
        input_channels.push((input, st.stream.channel_names.clone()));
    }
    let mut outputs = Vec::new();
    let logits = match &f.head {
        FusionHead::Late(h) => {
            let mut sum: Option<String> = None;
            for (l, z) in h.heads.iter().zip(&latents) {
                let y = linear(&mut g, z, l);
                sum = Some(match sum {
                    None => y,
                    Some(s) => g.op("Add", &[&s, &y], vec![]),
                });
            }
            sum.expect("at least one modality")
        }
        FusionHead::Moe(h) => {
            let refs: Vec<&str> = latents.iter().map(String::as_str).collect();
            let mut gate = g.op("Concat", &refs, vec![Attr::Int("axis", 1)]);
            for (i, l) in h.gate.iter().enumerate() {
                gate = linear(&mut g, &gate, l);
                if i + 1 < h.gate.len() {
                    gate = g.op("Relu", &[&gate], vec![]);
                }
            }
            let w = g.op("Softmax", &[&gate], vec![Attr::Int("axis", 1)]); // [N, M]
            let axis1 = g.ints("axis1", &[1]);
            let experts: Vec<String> = h
                .experts
                .iter()
                .zip(&latents)
                .map(|(l, z)| {
                    let y = linear(&mut g, z, l);
                    g.op("Unsqueeze", &[&y, &axis1], vec![])
                })
                .collect();
            let refs: Vec<&str> = experts.iter().map(String::as_str).collect();
            let experts = g.op("Concat", &refs, vec![Attr::Int("axis", 1)]); // [N, M, K]
            let axis2 = g.ints("axis2", &[2]);
            let w3 = g.op("Unsqueeze", &[&w, &axis2], vec![]);
            let mixed = g.op("Mul", &[&experts, &w3], vec![]);
            g.op_named("Unsqueeze", &[&w, &axis1], vec![], "modality_weights");
            outputs.push(("modality_weights".to_string(), vec![b.clone(), Dim::Fixed(1), Dim::Fixed(latents.len())]));
            g.op("ReduceSum", &[&mixed, &axis1], vec![Attr::Int("keepdims", 0)])
        }
        FusionHead::Mid(h) => {
            let refs: Vec<&str> = latents.iter().map(String::as_str).collect();
            let z = g.op("Concat", &refs, vec![Attr::Int("axis", 1)]);
            let y = linear(&mut g, &z, &h.fc);
            let y = g.op("Relu", &[&y], vec![]);
            linear(&mut g, &y, &h.out)
        }
        FusionHead::Lmf(h) => {
            // z₁ · W over the extended latent (z, 1) = z · W[:, :d] + W[:, d]: no ones column to
            // build for a dynamic batch.
            let mut fused: Option<String> = None;
            for (w, z) in h.factors.iter().zip(&latents) {
                let [rank, d1, out] = w.val().dims();
                let v = crate::layers::param(w);
                let (mut head, mut last) = (Vec::new(), Vec::new());
                for r in 0..rank {
                    head.extend_from_slice(&v[r * d1 * out..(r * d1 + d1 - 1) * out]);
                    last.extend_from_slice(&v[(r * d1 + d1 - 1) * out..(r + 1) * d1 * out]);
                }
                let wa = g.floats("lmf_w", &[rank, d1 - 1, out], head);
                let wb = g.floats("lmf_w_one", &[rank, 1, out], last);
                let proj = g.op("MatMul", &[z, &wa], vec![]); // [R, N, out]
                let proj = g.op("Add", &[&proj, &wb], vec![]);
                fused = Some(match fused {
                    None => proj,
                    Some(f) => g.op("Mul", &[&f, &proj], vec![]),
                });
            }
            let fused = fused.expect("at least one modality");
            let rw = crate::layers::param(&h.rank_weights);
            let rw = g.floats("rank_weights", &[rw.len(), 1, 1], rw);
            let weighted = g.op("Mul", &[&fused, &rw], vec![]);
            let axis0 = g.ints("axis0", &[0]);
            let sum = g.op("ReduceSum", &[&weighted, &axis0], vec![Attr::Int("keepdims", 0)]);
            let bias = crate::layers::param(&h.bias);
            let bias = g.floats("lmf_bias", &[bias.len()], bias);
            g.op("Add", &[&sum, &bias], vec![])
        }
    };
    let mut head = head_outputs(&mut g, &logits, m, &b);
    head.append(&mut outputs);
    let outputs = head;
    let graph = g.finish(name, &inputs, &outputs);
    let class_names = if m.target_scale.is_some() { Vec::new() } else { m.class_names.clone() };
    let mut summary = OnnxSummary::new(name, (&inputs, &outputs), m.channel_names.clone(), input_channels, class_names, None);
    let doc = format!(
        "{name}: one input per modality, each raw rows of its channels (the standardiser is inside the graph), exactly {t} steps; \
         `touchstone.input_channels` names each input's channels"
    );
    let mut extra = novelty_metadata(m);
    extra.push(("touchstone.input_channels", crate::json(&summary.input_channels)));
    let bytes = encode(graph, &mut summary, doc, (&m.standardizer, t, m.data_spec.as_str()), extra)?;
    Ok((bytes, summary))
}

/// `(x - mean) / sd` over the last axis of graph input `input`.
fn standardised(g: &mut Graph, input: &str, mean: Vec<f32>, sd: Vec<f32>) -> String {
    let c = mean.len();
    let mean = g.floats("channel_mean", &[c], mean);
    let sd = g.floats("channel_sd", &[c], sd);
    let centred = g.op("Sub", &[input, &mean], vec![]);
    g.op("Div", &[&centred, &sd], vec![])
}

/// `[N, 1, len]`: 1 where the step is below `steps` (int64 `[N]`), else 0.
fn step_mask(g: &mut Graph, steps: &str, len: usize) -> String {
    let range = g.ints_shaped("step_range", &[1, len], &(0..len as i64).collect::<Vec<_>>());
    let axis1 = g.ints("axis1", &[1]);
    let limit = g.op("Unsqueeze", &[steps, &axis1], vec![]); // [N, 1]
    let below = g.op("Less", &[&range, &limit], vec![]); // [N, len]
    let below = g.op("Cast", &[&below], vec![Attr::Int("to", 1)]);
    g.op("Unsqueeze", &[&below, &axis1], vec![])
}

/// A fusion model's series encoder on standardised `x` `[N, T, C_m]`: three Conv1d (k5, s2) +
/// ReLU, the LSTM's hidden state at the last real step, FC + ReLU, FC → `[N, latent]`. With
/// `steps` (each sequence's real steps), padded steps are zeroed before the first convolution and
/// after each (their real length halving, rounded up), as the encoder does in Touchstone.
fn series_encoder(g: &mut Graph, x: &str, e: &SeriesEncoder, t: usize, steps: Option<&str>) -> Result<String, String> {
    let mut h = transpose(g, x, &[0, 2, 1]); // [N, C, T]
    let mut len = t;
    let mut real = steps.map(str::to_string);
    if let Some(r) = &real {
        let mask = step_mask(g, r, len);
        h = g.op("Mul", &[&h, &mask], vec![]);
    }
    for c in &e.convs {
        let (y, l) = conv1d(g, &h, c, len);
        h = g.op("Relu", &[&y], vec![]);
        len = l;
        if let Some(r) = real.as_mut() {
            let (one, two) = (g.ints_shaped("one", &[], &[1]), g.ints_shaped("two", &[], &[2]));
            let plus = g.op("Add", &[r.as_str(), &one], vec![]);
            *r = g.op("Div", &[&plus, &two], vec![]); // ⌈r / 2⌉
            let mask = step_mask(g, r, len);
            h = g.op("Mul", &[&h, &mask], vec![]);
        }
    }
    let seq = transpose(g, &h, &[2, 0, 1]); // [T', N, F]
    let lens = real.map(|r| g.op("Cast", &[&r], vec![Attr::Int("to", 6)])); // int32, as LSTM reads it
    let (_, last) = lstm(g, &seq, &e.lstm, false, lens.as_deref()).map_err(|e| format!("export --format onnx: {e}"))?;
    let axis0 = g.ints("axis0", &[0]);
    let last = g.op("Squeeze", &[&last, &axis0], vec![]); // [N, H]
    let y = linear(g, &last, &e.fc);
    let y = g.op("Relu", &[&y], vec![]);
    Ok(linear(g, &y, &e.out))
}

/// A static modality (one reading, `width` values per sample): the ReLU MLP → `[N, latent]`.
fn static_encoder(g: &mut Graph, x: &str, e: &StaticEncoder, width: usize) -> String {
    let mut h = reshape(g, x, &[0, width as i64]);
    for l in &e.layers {
        let y = linear(g, &h, l);
        h = g.op("Relu", &[&y], vec![]);
    }
    linear(g, &h, &e.out)
}

/// An image modality `[N, H·W, C]` (row-major pixels): two strided Conv2d + ReLU, flattened,
/// FC + ReLU, FC → `[N, latent]`.
fn image_encoder(g: &mut Graph, x: &str, e: &ImageEncoder) -> String {
    let c = e.convs[0].weight.val().dims()[1];
    let img = reshape(g, x, &[0, e.height as i64, e.width as i64, c as i64]);
    let mut h = transpose(g, &img, &[0, 3, 1, 2]);
    let mut size = [e.height, e.width];
    for conv in &e.convs {
        let (y, s) = conv2d(g, &h, conv, size);
        h = g.op("Relu", &[&y], vec![]);
        size = s;
    }
    let flat = reshape(g, &h, &[0, -1]);
    let y = linear(g, &flat, &e.fc);
    let y = g.op("Relu", &[&y], vec![]);
    linear(g, &y, &e.out)
}

/// The model file around `graph`: opset, producer, `doc`, and the `metadata_props` a caller
/// needs to feed it (the summary's names and shapes, `seq_len`, the standardiser, the data spec,
/// then `extra`), all as JSON text. Sets the summary's size.
pub(crate) fn encode(
    graph: onnx_protobuf::GraphProto,
    summary: &mut OnnxSummary,
    doc: String,
    (standardizer, seq_len, data_spec): (&touchstone_data::transform::Standardizer, usize, &str),
    extra: Vec<(&str, String)>,
) -> Result<Vec<u8>, String> {
    let mut proto = ModelProto::new();
    proto.ir_version = IR_VERSION;
    let mut opset = OperatorSetIdProto::new();
    opset.version = OPSET;
    proto.opset_import = vec![opset];
    proto.producer_name = "touchstone".into();
    proto.producer_version = env!("CARGO_PKG_VERSION").into();
    proto.doc_string = doc;
    proto.graph = Some(graph).into();
    let s = &*summary;
    let entries: Vec<(&str, String)> = vec![
        ("touchstone.model", s.model.clone()),
        ("touchstone.inputs", crate::json(&s.inputs)),
        ("touchstone.outputs", crate::json(&s.outputs)),
        ("touchstone.channel_names", crate::json(&s.channel_names)),
        ("touchstone.class_names", crate::json(&s.class_names)),
        ("touchstone.seq_len", seq_len.to_string()),
        ("touchstone.channel_mean", crate::json(&standardizer.mean)),
        ("touchstone.channel_sd", crate::json(&standardizer.std)),
        ("touchstone.data_spec", data_spec.to_string()),
    ];
    proto.metadata_props = entries
        .into_iter()
        .chain(extra)
        .map(|(k, v)| {
            let mut e = StringStringEntryProto::new();
            e.key = k.into();
            e.value = v;
            e
        })
        .collect();
    let bytes = proto.write_to_bytes().map_err(|e| format!("export --format onnx: {}: encoding the graph: {e}", s.model))?;
    summary.bytes = bytes.len();
    Ok(bytes)
}

/// The spectrogram front-end (`touchstone_data::features`) on raw `x` `[N, T, C]`. Each chosen
/// channel's frames (`window` steps every `hop`) are one strided grouped `Conv` whose kernels
/// are the DFT's cosine and sine rows times the taper and the single-sided amplitude scale
/// (`2 / N`, `1 / N` at DC and Nyquist); the magnitude is √(re² + im²), then `ln(a + 1e-6)` with
/// `log=true`. (opset 17's `DFT` gives the same numbers but runtimes implement it unevenly; a
/// convolution is what every runtime and accelerator runs.) Returns `[N, frames, P·bins]`, bins
/// fastest as the front-end lays them out, and the frame count.
fn spectrogram(g: &mut Graph, x: &str, f: &FeatureInput, names: &[String]) -> Result<(String, usize), String> {
    let layout = f.front_end.layout(names, &[]).map_err(|e| format!("export --format onnx: {e}"))?;
    let sp = f.front_end.spectrogram();
    let (n, bins, p) = (sp.window, sp.bins(), layout.inputs.len());
    let frames = sp.frames(f.input_len);
    let taper = sp.taper_weights();
    let mut basis = Vec::with_capacity(p * 2 * bins * n);
    for _ in 0..p {
        for part in 0..2 {
            for b in 0..bins {
                let double = b != 0 && !(n % 2 == 0 && b == n / 2);
                let scale = if double { 2.0 } else { 1.0 } / n as f64;
                for (i, &w) in taper.iter().enumerate() {
                    let angle = 2.0 * std::f64::consts::PI * ((b * i) % n) as f64 / n as f64;
                    let wave = if part == 0 { angle.cos() } else { angle.sin() };
                    basis.push((w as f64 * wave * scale) as f32);
                }
            }
        }
    }
    let idx = g.ints("spectrogram_channels", &layout.inputs.iter().map(|&c| c as i64).collect::<Vec<_>>());
    let chosen = g.op("Gather", &[x, &idx], vec![Attr::Int("axis", 2)]); // [N, T, P]
    let chosen = transpose(g, &chosen, &[0, 2, 1]); // [N, P, T]
    let w = g.floats("dft_basis", &[p * 2 * bins, 1, n], basis);
    let attrs = vec![Attr::Ints("kernel_shape", vec![n as i64]), Attr::Ints("strides", vec![sp.hop as i64]), Attr::Int("group", p as i64)];
    let parts = g.op("Conv", &[&chosen, &w], attrs); // [N, P·2·bins, frames]
    let parts = reshape(g, &parts, &[0, p as i64, 2, bins as i64, frames as i64]);
    let squares = g.op("Mul", &[&parts, &parts], vec![]);
    let axis = g.ints("axis2", &[2]);
    let power = g.op("ReduceSum", &[&squares, &axis], vec![Attr::Int("keepdims", 0)]); // [N, P, bins, frames]
    let mut amplitude = g.op("Sqrt", &[&power], vec![]);
    if sp.log {
        let eps = g.scalar("log_eps", 1e-6);
        let shifted = g.op("Add", &[&amplitude, &eps], vec![]);
        amplitude = g.op("Log", &[&shifted], vec![]);
    }
    let flat = reshape(g, &amplitude, &[0, (p * bins) as i64, frames as i64]);
    Ok((transpose(g, &flat, &[0, 2, 1]), frames))
}

/// Vulpi et al.'s spectrogram CNN on standardised `x` `[N, frames, sensors·bins]`: the image
/// `[N, sensors, bins, frames]`, a 1×1 convolution, BatchNorm, a `k×k` "same" convolution,
/// ReLU, flattened (filter, bin, frame), the linear layer.
fn spectrogram_cnn(g: &mut Graph, x: &str, n: &SpectrogramCnn, t: usize) -> String {
    let img = reshape(g, x, &[0, t as i64, n.sensors as i64, n.bins as i64]);
    let img = transpose(g, &img, &[0, 2, 3, 1]);
    let (h, size) = conv2d(g, &img, &n.mix, [n.bins, t]);
    let h = batch_norm(g, &h, &n.norm);
    let (h, _) = conv2d(g, &h, &n.conv, size);
    let h = g.op("Relu", &[&h], vec![]);
    let flat = reshape(g, &h, &[0, -1]);
    linear(g, &flat, &n.out)
}

/// burn's post-norm TransformerEncoder (self-attention, GELU feed-forward), layer by layer.
fn encoder(g: &mut Graph, x: &str, enc: &TransformerEncoder) -> Result<String, String> {
    let mut h = x.to_string();
    for layer in &enc.layers {
        if layer.norm_first || layer.mha.quiet_softmax || !matches!(layer.pwff.activation, Activation::Gelu(_)) {
            return Err("export --format onnx: only the post-norm GELU encoder HAPTR builds is lowered".into());
        }
        let mha = &layer.mha;
        let (heads, d_k) = (mha.n_heads as i64, mha.d_k as i64);
        let split = |g: &mut Graph, l, perm: &[i64]| {
            let y = linear(g, &h, l);
            let y = reshape(g, &y, &[0, 0, heads, d_k]);
            transpose(g, &y, perm)
        };
        let q = split(g, &mha.query, &[0, 2, 1, 3]); // [N, H, T, d_k]
        let k = split(g, &mha.key, &[0, 2, 3, 1]); // [N, H, d_k, T]
        let v = split(g, &mha.value, &[0, 2, 1, 3]);
        let scores = g.op("MatMul", &[&q, &k], vec![]);
        let root = g.scalar("sqrt_dk", (mha.d_k as f32).sqrt());
        let scores = g.op("Div", &[&scores, &root], vec![]);
        let weights = g.op("Softmax", &[&scores], vec![Attr::Int("axis", -1)]);
        let context = g.op("MatMul", &[&weights, &v], vec![]);
        let context = transpose(g, &context, &[0, 2, 1, 3]);
        let context = reshape(g, &context, &[0, 0, mha.d_model as i64]);
        let attended = linear(g, &context, &mha.output);
        let sum = g.op("Add", &[&h, &attended], vec![]);
        h = layer_norm(g, &sum, &layer.norm_1);
        let inner = linear(g, &h, &layer.pwff.linear_inner);
        let inner = gelu(g, &inner);
        let outer = linear(g, &inner, &layer.pwff.linear_outer);
        let sum = g.op("Add", &[&h, &outer], vec![]);
        h = layer_norm(g, &sum, &layer.norm_2);
    }
    Ok(h)
}

/// HAPTR on standardised `x` `[N, T, F]` → logits `[N, K]` (no padding: every step is real).
fn haptr(g: &mut Graph, x: &str, h: &Haptr, t: usize) -> Result<String, String> {
    let p = linear(g, x, &h.projection);
    let p = layer_norm(g, &p, &h.projection_norm);
    let pe = g.floats("positions", &[1, t, h.d_model], h.positions[..t * h.d_model].to_vec());
    let p = g.op("Add", &[&p, &pe], vec![]);
    let e = encoder(g, &p, &h.encoder)?;
    let e = layer_norm(g, &e, &h.final_norm);
    let per_step = g.op("ReduceMean", &[&e], vec![Attr::Ints("axes", vec![2]), Attr::Int("keepdims", 0)]);
    let z = batch_norm(g, &per_step, &h.time_norm);
    Ok(linear(g, &z, &h.head))
}

/// HAPTR2: the Modality Attention Layer, then the HAPTR body on `[x, attended]`. Its softmax
/// output is the graph output `modality_weights` `[N, T, M]`. Returns (logits, M).
fn haptr2(g: &mut Graph, x: &str, h: &Haptr2, t: usize) -> Result<(String, usize), String> {
    let a = &h.attention;
    let squeezed: Vec<String> = a
        .squeeze
        .iter()
        .map(|s| {
            let idx = g.ints("modality_channels", &s.channels.iter().map(|&c| c as i64).collect::<Vec<_>>());
            let xm = g.op("Gather", &[x, &idx], vec![Attr::Int("axis", 2)]); // [N, T, c_m]
            let xm = transpose(g, &xm, &[0, 2, 1]); // [N, c_m, T]
            let (y, _) = conv1d(g, &xm, &s.conv, t);
            let y = batch_norm(g, &y, &s.norm);
            gelu(g, &y) // [N, 1, T]
        })
        .collect();
    let refs: Vec<&str> = squeezed.iter().map(String::as_str).collect();
    let mods = g.op("Concat", &refs, vec![Attr::Int("axis", 1)]); // [N, M, T]
    let n_mod = a.squeeze.len();
    let steps = transpose(g, &mods, &[0, 2, 1]); // [N, T, M]
    let q = linear(g, &steps, &a.query);
    let k = linear(g, &mods, &a.key); // [N, M, M]
    let v = linear(g, &mods, &a.value);
    let kt = transpose(g, &k, &[0, 2, 1]);
    let scores = g.op("MatMul", &[&q, &kt], vec![]);
    let root = g.scalar("sqrt_m", (n_mod as f32).sqrt());
    let scores = g.op("Div", &[&scores, &root], vec![]);
    g.op_named("Softmax", &[&scores], vec![Attr::Int("axis", 2)], "modality_weights");
    let mixed = g.op("MatMul", &["modality_weights", &v], vec![]);
    let attended = linear(g, &mixed, &a.output);
    let joined = g.op("Concat", &[x, &attended], vec![Attr::Int("axis", 2)]);
    Ok((haptr(g, &joined, &h.body, t)?, n_mod))
}

/// The stiffness nets: three Conv1d + BatchNorm + ReLU blocks, then global average pooling,
/// two stacked LSTMs (the last step) or a bidirectional LSTM (both final states), then the
/// ReLU head. `x` `[N, T, C]` → `[N, outputs]`.
fn conv_regressor(g: &mut Graph, x: &str, r: &ConvRegressor, t: usize) -> Result<String, String> {
    let mut h = transpose(g, x, &[0, 2, 1]); // [N, C, T]
    let mut len = t;
    for c in &r.convs {
        let (y, l) = conv1d(g, &h, &c.conv, len);
        let y = batch_norm(g, &y, &c.norm);
        h = g.op("Relu", &[&y], vec![]);
        len = l;
    }
    let features = match &r.recurrence {
        None => g.op("ReduceMean", &[&h], vec![Attr::Ints("axes", vec![2]), Attr::Int("keepdims", 0)]),
        Some(Recurrence::Stacked(layers)) => {
            let axis1 = g.ints("axis1", &[1]);
            let mut seq = transpose(g, &h, &[2, 0, 1]); // [T', N, F]
            let axis0 = g.ints("axis0", &[0]);
            let mut last = String::new();
            for l in layers {
                let (all, final_h) = lstm(g, &seq, l, false, None).map_err(|e| format!("export --format onnx: {e}"))?;
                seq = g.op("Squeeze", &[&all, &axis1], vec![]); // [T', N, H]
                last = final_h;
            }
            g.op("Squeeze", &[&last, &axis0], vec![]) // [N, H]
        }
        Some(Recurrence::Bidirectional(bi)) => {
            let axis0 = g.ints("axis0", &[0]);
            let seq = transpose(g, &h, &[2, 0, 1]);
            let (_, fwd) = lstm(g, &seq, &bi.forward, false, None).map_err(|e| format!("export --format onnx: {e}"))?;
            let (_, rev) = lstm(g, &seq, &bi.reverse, true, None).map_err(|e| format!("export --format onnx: {e}"))?;
            let fwd = g.op("Squeeze", &[&fwd, &axis0], vec![]);
            let rev = g.op("Squeeze", &[&rev, &axis0], vec![]);
            g.op("Concat", &[&fwd, &rev], vec![Attr::Int("axis", 1)])
        }
    };
    let mut z = features;
    for l in &r.head {
        let y = linear(g, &z, l);
        z = g.op("Relu", &[&y], vec![]);
    }
    Ok(linear(g, &z, &r.out))
}

/// The TCN: residual blocks of two dilated causal convolutions with ReLU (a 1×1 convolution on
/// the skip path where the width changes), the mean over time, then the ReLU MLP head.
fn tcn(g: &mut Graph, x: &str, n: &Tcn, t: usize) -> String {
    let mut h = transpose(g, x, &[0, 2, 1]); // [N, C, T]
    for b in &n.blocks {
        // Left-only padding of (k - 1)·d keeps every output length at T (burn's `narrow` to T
        // is then the identity).
        let (y, _) = conv1d(g, &h, &b.conv1, t);
        let y = g.op("Relu", &[&y], vec![]);
        let (y, _) = conv1d(g, &y, &b.conv2, t);
        let y = g.op("Relu", &[&y], vec![]);
        let res = match &b.skip {
            Some(s) => conv1d(g, &h, s, t).0,
            None => h.clone(),
        };
        let sum = g.op("Add", &[&y, &res], vec![]);
        h = g.op("Relu", &[&sum], vec![]);
    }
    let z = g.op("ReduceMean", &[&h], vec![Attr::Ints("axes", vec![2]), Attr::Int("keepdims", 0)]);
    let z = linear(g, &z, &n.fc);
    let z = g.op("Relu", &[&z], vec![]);
    linear(g, &z, &n.out)
}

/// CNN-RNN: Conv + BatchNorm + ReLU blocks, an LSTM, the hidden state of the last step, the
/// ReLU MLP head.
fn cnn_rnn(g: &mut Graph, x: &str, n: &CnnRnn, t: usize) -> Result<String, String> {
    let mut h = transpose(g, x, &[0, 2, 1]);
    for c in &n.convs {
        let (y, _) = conv1d(g, &h, &c.conv, t);
        let y = batch_norm(g, &y, &c.norm);
        h = g.op("Relu", &[&y], vec![]);
    }
    let seq = transpose(g, &h, &[2, 0, 1]); // [T, N, F]
    let last = match &n.rnn {
        Recurrent::Lstm(l) => lstm(g, &seq, l, false, None).map_err(|e| format!("export --format onnx: {e}"))?.1,
        Recurrent::Gru(_) => return Err("export --format onnx: cnn-rnn with a GRU is not lowered yet (the LSTM one is)".into()),
    };
    let axis0 = g.ints("axis0", &[0]);
    let last = g.op("Squeeze", &[&last, &axis0], vec![]);
    let z = linear(g, &last, &n.fc);
    let z = g.op("Relu", &[&z], vec![]);
    Ok(linear(g, &z, &n.out))
}
