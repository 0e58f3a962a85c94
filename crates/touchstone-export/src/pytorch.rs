//! HAPTR / HAPTR2 weights as a safetensors file in the reference PyTorch implementation's
//! `state_dict` layout (the public HAPTR code, as `docs/results/torch_train_bench.py` builds it:
//! `nn.Linear`, `nn.LayerNorm`, `nn.TransformerEncoder` with a final norm, `nn.BatchNorm1d`,
//! `nn.Conv1d`), so `model.load_state_dict(safetensors.torch.load_file(path))` loads them.
//!
//! `haptr_tensors` and `haptr2_tensors` (below) are the one name table: each PyTorch name is written
//! once, beside the burn field it comes from and the layout change it needs. PyTorch keeps a
//! Linear's weight as `[out, in]` (burn: `[in, out]`) and the query, key and value projections
//! of `nn.MultiheadAttention` packed as `in_proj_weight` `[3·d, d]` (burn: three Linears).

use crate::layers::param;
use burn::nn::conv::Conv1d;
use burn::nn::{BatchNorm, LayerNorm, Linear};
use burn::tensor::Tensor;
use safetensors::tensor::{Dtype, TensorView};
use std::collections::HashMap;
use touchstone_models::haptr::{Haptr, Haptr2};
use touchstone_models::{Classifier, TrainedModel};

/// One tensor of the file: its PyTorch name, shape and little-endian bytes.
struct Entry {
    name: String,
    dtype: Dtype,
    shape: Vec<usize>,
    bytes: Vec<u8>,
}

/// The tensors of one model, in the order the name table writes them.
#[derive(Default)]
struct Tensors(Vec<Entry>);

impl Tensors {
    fn f32(&mut self, name: String, shape: &[usize], v: &[f32]) {
        assert_eq!(shape.iter().product::<usize>(), v.len(), "{name}: {shape:?}");
        self.0.push(Entry { name, dtype: Dtype::F32, shape: shape.to_vec(), bytes: v.iter().flat_map(|x| x.to_le_bytes()).collect() });
    }

    /// `nn.Linear`: `weight` `[out, in]` (burn's `[in, out]` transposed), `bias` `[out]`.
    fn linear(&mut self, prefix: &str, l: &Linear) {
        let [n_in, n_out] = l.weight.val().dims();
        self.f32(format!("{prefix}.weight"), &[n_out, n_in], &transposed(&param(&l.weight), n_in, n_out));
        let bias = l.bias.as_ref().map(param).unwrap_or_else(|| vec![0.0; n_out]);
        self.f32(format!("{prefix}.bias"), &[n_out], &bias);
    }

    /// `nn.LayerNorm`: `weight` (γ), `bias` (β).
    fn layer_norm(&mut self, prefix: &str, n: &LayerNorm) {
        let g = param(&n.gamma);
        let b = n.beta.as_ref().map(param).unwrap_or_else(|| vec![0.0; g.len()]);
        self.f32(format!("{prefix}.weight"), &[g.len()], &g);
        self.f32(format!("{prefix}.bias"), &[b.len()], &b);
    }

    /// `nn.BatchNorm1d`: `weight`, `bias`, `running_mean`, `running_var`, and
    /// `num_batches_tracked` (int64; burn does not count batches, so 0: PyTorch reads it only
    /// when momentum is None, and `load_state_dict` expects the key).
    fn batch_norm(&mut self, prefix: &str, bn: &BatchNorm) {
        let c = bn.gamma.val().dims()[0];
        self.f32(format!("{prefix}.weight"), &[c], &param(&bn.gamma));
        self.f32(format!("{prefix}.bias"), &[c], &param(&bn.beta));
        self.f32(format!("{prefix}.running_mean"), &[c], &values(bn.running_mean.value()));
        self.f32(format!("{prefix}.running_var"), &[c], &values(bn.running_var.value()));
        self.0.push(Entry { name: format!("{prefix}.num_batches_tracked"), dtype: Dtype::I64, shape: vec![], bytes: 0i64.to_le_bytes().to_vec() });
    }

    /// `nn.Conv1d`: `weight` `[out, in / groups, k]` (the same layout in burn), `bias`.
    fn conv1d(&mut self, prefix: &str, c: &Conv1d) {
        let dims = c.weight.val().dims();
        self.f32(format!("{prefix}.weight"), &dims, &param(&c.weight));
        let bias = c.bias.as_ref().map(param).unwrap_or_else(|| vec![0.0; dims[0]]);
        self.f32(format!("{prefix}.bias"), &[dims[0]], &bias);
    }
}

fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().iter::<f32>().collect()
}

/// `[rows][cols]` row-major → `[cols][rows]`.
fn transposed(v: &[f32], rows: usize, cols: usize) -> Vec<f32> {
    (0..cols).flat_map(|c| (0..rows).map(move |r| v[r * cols + c])).collect()
}

/// HAPTR under `prefix` (`""`, or `"body."` inside HAPTR2): the reference's names.
fn haptr_tensors(t: &mut Tensors, prefix: &str, h: &Haptr) {
    t.linear(&format!("{prefix}projection"), &h.projection);
    t.layer_norm(&format!("{prefix}projection_norm"), &h.projection_norm);
    for (i, layer) in h.encoder.layers.iter().enumerate() {
        let p = format!("{prefix}encoder.layers.{i}");
        let mha = &layer.mha;
        // q, k, v stacked along the output axis, each `[d, d]` in PyTorch's `[out, in]`.
        let d = mha.d_model;
        let (mut w, mut b) = (Vec::with_capacity(3 * d * d), Vec::with_capacity(3 * d));
        for l in [&mha.query, &mha.key, &mha.value] {
            w.extend(transposed(&param(&l.weight), d, d));
            b.extend(l.bias.as_ref().map(param).unwrap_or_else(|| vec![0.0; d]));
        }
        t.f32(format!("{p}.self_attn.in_proj_weight"), &[3 * d, d], &w);
        t.f32(format!("{p}.self_attn.in_proj_bias"), &[3 * d], &b);
        t.linear(&format!("{p}.self_attn.out_proj"), &mha.output);
        t.linear(&format!("{p}.linear1"), &layer.pwff.linear_inner);
        t.linear(&format!("{p}.linear2"), &layer.pwff.linear_outer);
        // Post-norm: burn's norm_1 follows the attention, as PyTorch's norm1 does.
        t.layer_norm(&format!("{p}.norm1"), &layer.norm_1);
        t.layer_norm(&format!("{p}.norm2"), &layer.norm_2);
    }
    t.layer_norm(&format!("{prefix}encoder.norm"), &h.final_norm);
    t.batch_norm(&format!("{prefix}time_norm"), &h.time_norm);
    t.linear(&format!("{prefix}head"), &h.head);
    // The sinusoidal table is a registered buffer of the reference module.
    let steps = h.positions.len() / h.d_model;
    t.f32(format!("{prefix}positions"), &[steps, h.d_model], &h.positions);
}

/// HAPTR2: the Modality Attention Layer (`attention.*`) and the HAPTR body (`body.*`).
fn haptr2_tensors(t: &mut Tensors, h: &Haptr2) {
    let a = &h.attention;
    for (j, s) in a.squeeze.iter().enumerate() {
        t.conv1d(&format!("attention.convs.{j}"), &s.conv);
        t.batch_norm(&format!("attention.norms.{j}"), &s.norm);
    }
    t.linear("attention.query", &a.query);
    t.linear("attention.key", &a.key);
    t.linear("attention.value", &a.value);
    t.linear("attention.output", &a.output);
    haptr_tensors(t, "body.", &h.body);
}

/// The safetensors bytes of a HAPTR / HAPTR2 model in the reference PyTorch layout, with the
/// model's name, hyper-parameters, channel and class names and standardiser in `__metadata__`.
pub fn safetensors_model(model: &TrainedModel) -> Result<Vec<u8>, String> {
    let m = &model.manifest;
    let mut t = Tensors::default();
    match &model.net {
        Classifier::Haptr(h) => haptr_tensors(&mut t, "", h),
        Classifier::Haptr2(h) => haptr2_tensors(&mut t, h),
        _ => {
            return Err(format!(
            "export --format safetensors: {}: only haptr-* and haptr2-* have a reference PyTorch layout to write (--format onnx exports the others)",
            m.model
        ))
        }
    }
    let metadata: HashMap<String, String> = [
        ("format", "pt".to_string()),
        ("touchstone.model", m.model.clone()),
        ("touchstone.layout", "the reference PyTorch HAPTR / HAPTR2 state_dict (docs/results/torch_train_bench.py)".to_string()),
        ("touchstone.config", crate::json(&m.config)),
        ("touchstone.seq_len", model.seq_len().to_string()),
        ("touchstone.channel_names", crate::json(&m.channel_names)),
        ("touchstone.class_names", crate::json(&m.class_names)),
        ("touchstone.modalities", crate::json(&m.modalities)),
        ("touchstone.channel_mean", crate::json(&m.standardizer.mean)),
        ("touchstone.channel_sd", crate::json(&m.standardizer.std)),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect();
    let views = t.0.iter().map(|e| (e.name.as_str(), TensorView::new(e.dtype, e.shape.clone(), &e.bytes).expect("shape and bytes agree")));
    safetensors::serialize(views, Some(metadata)).map_err(|e| format!("export --format safetensors: {}: {e}", m.model))
}
