//! burn's layers as ONNX nodes, each computing what the layer's `forward` computes in inference
//! mode (BatchNorm on its running statistics, dropout the identity).

use crate::graph::{Attr, Graph};
use burn::module::Param;
use burn::nn::activation::Activation;
use burn::nn::conv::{Conv1d, Conv2d};
use burn::nn::{BatchNorm, LayerNorm, Linear, Lstm, PaddingConfig1d, PaddingConfig2d};
use burn::tensor::Tensor;

/// burn's LayerNorm epsilon: its field is private, and every LayerNorm here is built with the
/// default (`LayerNormConfig::new(d)`), as the fast engine also assumes.
const LAYER_NORM_EPS: f32 = 1e-5;

fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().iter::<f32>().collect()
}

pub(crate) fn param<const D: usize>(p: &Param<Tensor<D>>) -> Vec<f32> {
    values(p.val())
}

/// `x · W + b` over the last axis (burn keeps `W` as `[d_in, d_out]`).
pub fn linear(g: &mut Graph, x: &str, l: &Linear) -> String {
    let [n_in, n_out] = l.weight.val().dims();
    let w = g.floats("linear_w", &[n_in, n_out], param(&l.weight));
    let y = g.op("MatMul", &[x, &w], vec![]);
    match &l.bias {
        Some(b) => {
            let b = g.floats("linear_b", &[n_out], param(b));
            g.op("Add", &[&y, &b], vec![])
        }
        None => y,
    }
}

/// LayerNorm over the last axis (`LayerNormalization`, opset 17).
pub fn layer_norm(g: &mut Graph, x: &str, n: &LayerNorm) -> String {
    let gamma = param(&n.gamma);
    let d = gamma.len();
    let beta = n.beta.as_ref().map(param).unwrap_or_else(|| vec![0.0; d]);
    let (gamma, beta) = (g.floats("ln_gamma", &[d], gamma), g.floats("ln_beta", &[d], beta));
    g.op("LayerNormalization", &[x, &gamma, &beta], vec![Attr::Int("axis", -1), Attr::Float("epsilon", LAYER_NORM_EPS)])
}

/// Inference-mode BatchNorm over axis 1 of `x` (`[N, C]` or `[N, C, T]`).
pub fn batch_norm(g: &mut Graph, x: &str, bn: &BatchNorm) -> String {
    let c = bn.gamma.val().dims()[0];
    let scale = g.floats("bn_gamma", &[c], param(&bn.gamma));
    let bias = g.floats("bn_beta", &[c], param(&bn.beta));
    let mean = g.floats("bn_mean", &[c], values(bn.running_mean.value()));
    let var = g.floats("bn_var", &[c], values(bn.running_var.value()));
    g.op("BatchNormalization", &[x, &scale, &bias, &mean, &var], vec![Attr::Float("epsilon", bn.epsilon as f32)])
}

/// burn's `Same` padding of one axis (its arithmetic: dilation ignored, as burn does).
fn same_padding(size: usize, k: usize, stride: usize) -> (usize, usize) {
    let out = size.div_ceil(stride);
    let total = if out > 0 { ((out - 1) * stride + k).saturating_sub(size) } else { 0 };
    (total / 2, total - total / 2)
}

/// The (start, end) padding of a 1-D convolution.
fn pads_1d(p: &PaddingConfig1d, size: usize, k: usize, stride: usize) -> (usize, usize) {
    match p {
        PaddingConfig1d::Valid => (0, 0),
        PaddingConfig1d::Explicit(a, b) => (*a, *b),
        PaddingConfig1d::Same => same_padding(size, k, stride),
    }
}

/// A 1-D convolution of `x` `[N, C, len]`; returns the output and its length.
pub fn conv1d(g: &mut Graph, x: &str, c: &Conv1d, len: usize) -> (String, usize) {
    let dims = c.weight.val().dims();
    let w = g.floats("conv_w", &dims, param(&c.weight));
    let (a, b) = pads_1d(&c.padding, len, c.kernel_size, c.stride);
    let attrs = vec![
        Attr::Ints("kernel_shape", vec![c.kernel_size as i64]),
        Attr::Ints("strides", vec![c.stride as i64]),
        Attr::Ints("dilations", vec![c.dilation as i64]),
        Attr::Ints("pads", vec![a as i64, b as i64]),
        Attr::Int("group", c.groups as i64),
    ];
    let y = match &c.bias {
        Some(bias) => {
            let bias = g.floats("conv_b", &[dims[0]], param(bias));
            g.op("Conv", &[x, &w, &bias], attrs)
        }
        None => g.op("Conv", &[x, &w], attrs),
    };
    let span = c.dilation * (c.kernel_size - 1) + 1;
    (y, (len + a + b - span) / c.stride + 1)
}

/// A 2-D convolution of `x` `[N, C, H, W]` (`size`: H, W); returns the output and its size.
pub fn conv2d(g: &mut Graph, x: &str, c: &Conv2d, size: [usize; 2]) -> (String, [usize; 2]) {
    let dims = c.weight.val().dims();
    let w = g.floats("conv2d_w", &dims, param(&c.weight));
    let ((top, bottom), (left, right)) = match &c.padding {
        PaddingConfig2d::Valid => ((0, 0), (0, 0)),
        // burn's order: top, left, bottom, right.
        PaddingConfig2d::Explicit(t, l, b, r) => ((*t, *b), (*l, *r)),
        PaddingConfig2d::Same => (same_padding(size[0], c.kernel_size[0], c.stride[0]), same_padding(size[1], c.kernel_size[1], c.stride[1])),
    };
    let attrs = vec![
        Attr::Ints("kernel_shape", c.kernel_size.iter().map(|&k| k as i64).collect()),
        Attr::Ints("strides", c.stride.iter().map(|&s| s as i64).collect()),
        Attr::Ints("dilations", c.dilation.iter().map(|&d| d as i64).collect()),
        // ONNX's order: every axis's start, then every axis's end.
        Attr::Ints("pads", vec![top as i64, left as i64, bottom as i64, right as i64]),
        Attr::Int("group", c.groups as i64),
    ];
    let y = match &c.bias {
        Some(bias) => {
            let bias = g.floats("conv2d_b", &[dims[0]], param(bias));
            g.op("Conv", &[x, &w, &bias], attrs)
        }
        None => g.op("Conv", &[x, &w], attrs),
    };
    let out = |axis: usize, pad: usize| (size[axis] + pad - (c.dilation[axis] * (c.kernel_size[axis] - 1) + 1)) / c.stride[axis] + 1;
    (y, [out(0, top + bottom), out(1, left + right)])
}

/// The exact (erf) GELU burn uses: `x · (1 + erf(x / √2)) / 2` (opset 17 has no `Gelu`).
pub fn gelu(g: &mut Graph, x: &str) -> String {
    let inv_sqrt2 = g.scalar("inv_sqrt2", std::f32::consts::FRAC_1_SQRT_2);
    let (one, half) = (g.scalar("one", 1.0), g.scalar("half", 0.5));
    let scaled = g.op("Mul", &[x, &inv_sqrt2], vec![]);
    let erf = g.op("Erf", &[&scaled], vec![]);
    let plus = g.op("Add", &[&erf, &one], vec![]);
    let prod = g.op("Mul", &[x, &plus], vec![]);
    g.op("Mul", &[&prod, &half], vec![])
}

/// `Transpose` with `perm`.
pub fn transpose(g: &mut Graph, x: &str, perm: &[i64]) -> String {
    g.op("Transpose", &[x], vec![Attr::Ints("perm", perm.to_vec())])
}

/// `Reshape` to `shape` (0 keeps that input dimension: the batch stays dynamic).
pub fn reshape(g: &mut Graph, x: &str, shape: &[i64]) -> String {
    let s = g.ints("shape", shape);
    g.op("Reshape", &[x, &s], vec![])
}

/// burn's LSTM (gates i, f, g, o; sigmoid, tanh; no clipping) as ONNX's `LSTM` op, whose gate
/// order is i, o, f, c and which keeps input weights `[4H, in]`, recurrent weights `[4H, H]`
/// and the biases `Wb`, `Rb` apart. `x`: `[T, N, in]`; `reverse` runs it backwards;
/// `steps` (int32 `[N]`, optional) are each sequence's real steps, and the last hidden state is
/// then the one at each sequence's last real step. Returns (all hidden states `[T, 1, N, H]`,
/// the last `[1, N, H]`).
pub fn lstm(g: &mut Graph, x: &str, l: &Lstm, reverse: bool, steps: Option<&str>) -> Result<(String, String), String> {
    let plain = !l.input_forget
        && l.clip.is_none()
        && matches!(l.gate_activation, Activation::Sigmoid(_))
        && matches!(l.cell_activation, Activation::Tanh(_))
        && matches!(l.hidden_activation, Activation::Tanh(_));
    let forget = l
        .forget_gate
        .as_ref()
        .filter(|_| plain)
        .ok_or_else(|| "only the standard LSTM (sigmoid gates, tanh, a forget gate, no clipping) is exported".to_string())?;
    let gates = [&l.input_gate, &l.output_gate, forget, &l.cell_gate];
    let h = l.d_hidden;
    let n_in = l.input_gate.input_transform.weight.val().dims()[0];
    let (mut w, mut r, mut wb, mut rb) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for gate in gates {
        // burn's `[in][H]` transposed to ONNX's `[H][in]` rows.
        let (wi, wh) = (param(&gate.input_transform.weight), param(&gate.hidden_transform.weight));
        for j in 0..h {
            w.extend((0..n_in).map(|i| wi[i * h + j]));
            r.extend((0..h).map(|i| wh[i * h + j]));
        }
        wb.extend(gate.input_transform.bias.as_ref().map(param).unwrap_or_else(|| vec![0.0; h]));
        rb.extend(gate.hidden_transform.bias.as_ref().map(param).unwrap_or_else(|| vec![0.0; h]));
    }
    wb.extend(rb);
    let w = g.floats("lstm_w", &[1, 4 * h, n_in], w);
    let r = g.floats("lstm_r", &[1, 4 * h, h], r);
    let b = g.floats("lstm_b", &[1, 8 * h], wb);
    let mut attrs = vec![Attr::Int("hidden_size", h as i64)];
    if reverse {
        attrs.push(Attr::Str("direction", "reverse"));
    }
    let out = match steps {
        Some(steps) => g.op_n("LSTM", &[x, &w, &r, &b, steps], attrs, 2),
        None => g.op_n("LSTM", &[x, &w, &r, &b], attrs, 2),
    };
    Ok((out[0].clone(), out[1].clone()))
}
