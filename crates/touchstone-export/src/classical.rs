//! MiniROCKET folders as ONNX graphs: the standardiser, the transform (shifted copies of each
//! channel, the 84 kernels' responses, the comparison with every bias, the proportion of
//! positive values) and the linear head, on raw rows as `touchstone predict` takes them.
//!
//! A feature is the fraction of steps where a response exceeds a bias drawn from training
//! responses, so a response one rounding step away from what Touchstone computes can flip it.
//! The graph therefore adds and multiplies in Touchstone's order (`minirocket::MiniRocketParts`
//! says which), and picks each kernel's channels with exact 0/1 masks instead of a matrix
//! product, whose summation order a runtime chooses. The heads compute as the classical heads
//! do: the ridge in f64, the Adam heads' f32 products summed in f64.
//!
//! Not exported, and why: ROCKET's 10,000 random kernels each have their own length, dilation,
//! padding and channels, and `Conv` sums in the runtime's order, so matching its features
//! exactly would take a graph of one node chain per kernel; KNN-DTW is a dynamic programme over
//! the stored training series, which ONNX has no operator for (a `Loop` per cell would run
//! orders of magnitude slower than the engine).

use crate::graph::{Attr, Dim, Graph};
use crate::layers::{reshape, transpose};
use crate::onnx::{encode, Batch, OnnxSummary};
use touchstone_classic::features::{HeadArithmetic, LinearParts};
use touchstone_classic::method::Fitted;
use touchstone_classic::minirocket::{kernel_indices, MiniRocketParts, KERNEL_LEN, N_KERNELS};
use touchstone_models::ClassicalModel;

/// ONNX's element types used here (`TensorProto.DataType`).
const FLOAT: i64 = 1;
const DOUBLE: i64 = 11;

/// The ONNX bytes of a classical folder and what they hold; only MiniROCKET is lowered.
pub fn classical_onnx_model(model: &ClassicalModel, batch: Batch) -> Result<(Vec<u8>, OnnxSummary), String> {
    let m = &model.manifest;
    let name = m.model.as_str();
    let (transform, head, regression) = match &model.fitted {
        Fitted::MiniRocketClasses(f) => (&f.transform, f.head.parts(), false),
        Fitted::MiniRocketValues(f) => (&f.transform, f.head.parts(), true),
        _ => {
            return Err(format!(
                "export --format onnx: {name}: only MiniROCKET of the classical methods is exported (ROCKET's random kernels \
                 and KNN-DTW's dynamic programme have no exact ONNX form)"
            ))
        }
    };
    let (t, c) = (m.seq_len, m.channel_names.len());
    let mut g = Graph::default();
    // The standardiser, as the classical path applies it: (v - mean) / sd per channel, in f32.
    let mean = g.floats("channel_mean", &[c], m.standardizer.mean.clone());
    let sd = g.floats("channel_sd", &[c], m.standardizer.std.clone());
    let centred = g.op("Sub", &["signal", &mean], vec![]);
    let x = g.op("Div", &[&centred, &sd], vec![]);
    let features = minirocket(&mut g, &x, &transform.parts(), t, c);
    let decision = linear_head(&mut g, &features, &head);
    let b = batch.dim();
    let outputs = if regression {
        let (y_mean, y_scale) = (g.doubles("y_mean", &[], vec![head.y_mean]), g.doubles("y_scale", &[], vec![head.y_scale]));
        let scaled = g.op("Mul", &[&decision, &y_scale], vec![]);
        let value = g.op("Add", &[&y_mean, &scaled], vec![]);
        g.op_named("Cast", &[&value], vec![Attr::Int("to", FLOAT)], "value");
        vec![("value".to_string(), vec![b.clone(), Dim::Fixed(1)])]
    } else {
        let k = m.class_names.len();
        if head.outputs != k {
            return Err(format!("export --format onnx: {name}: the head has {} outputs for {k} classes", head.outputs));
        }
        match head.arithmetic {
            // The ridge's classes are one-hot: the first of the largest decision values.
            HeadArithmetic::F64 => {
                let class = g.op("ArgMax", &[&decision], vec![Attr::Int("axis", 1), Attr::Int("keepdims", 0), Attr::Int("select_last_index", 0)]);
                let depth = g.ints_shaped("classes", &[], &[k as i64]);
                let values = g.floats("one_hot", &[2], vec![0.0, 1.0]);
                g.op_named("OneHot", &[&class, &depth, &values], vec![Attr::Int("axis", -1)], "probabilities");
            }
            HeadArithmetic::F32Products => {
                let p = g.op("Softmax", &[&decision], vec![Attr::Int("axis", 1)]);
                g.op_named("Cast", &[&p], vec![Attr::Int("to", FLOAT)], "probabilities");
            }
        }
        g.op_named("Cast", &[&decision], vec![Attr::Int("to", FLOAT)], "decision");
        vec![("probabilities".to_string(), vec![b.clone(), Dim::Fixed(k)]), ("decision".to_string(), vec![b.clone(), Dim::Fixed(k)])]
    };
    let inputs = vec![("signal".to_string(), vec![b, Dim::Fixed(t), Dim::Fixed(c)])];
    let graph = g.finish(name, &inputs, &outputs);
    let class_names = m.class_names.clone();
    let mut summary = OnnxSummary::new(
        name,
        (&inputs, &outputs),
        m.channel_names.clone(),
        vec![("signal".to_string(), m.channel_names.clone())],
        class_names,
        None,
    );
    let doc = format!(
        "{name}: input `signal` holds raw rows (the standardiser is inside the graph), exactly {t} steps of {c} channels \
         (MiniROCKET reads no padding: every series has the training length)"
    );
    let extra = vec![("touchstone.n_features", m.n_features.to_string())];
    let bytes = encode(graph, &mut summary, doc, (&m.standardizer, t, m.data_spec.as_str()), extra)?;
    Ok((bytes, summary))
}

/// The MiniROCKET features `[N, F]` of standardised `x` `[N, T, C]`, in Touchstone's order
/// (dilation, kernel, bias) and arithmetic.
fn minirocket(g: &mut Graph, x: &str, tr: &MiniRocketParts, t: usize, c: usize) -> String {
    let series = transpose(g, x, &[0, 2, 1]); // [N, C, T]
    let kernels = kernel_indices();
    let (axis1, axis2, axis3) = (g.ints("axis1", &[1]), g.ints("axis2", &[2]), g.ints("axis3", &[3]));
    let three = g.scalar("three", 3.0);
    let mut blocks = Vec::with_capacity(tr.dilations.len());
    let mut first_bias = 0;
    for (di, &d) in tr.dilations.iter().enumerate() {
        let pad = (KERNEL_LEN - 1) * d / 2;
        // s_j[i] = x[i + (j - 4)·d], zero beyond the ends: a gather from the zero-padded series.
        let pads = g.ints("pads", &[0, 0, pad as i64, 0, 0, pad as i64]);
        let padded = g.op("Pad", &[&series, &pads], vec![]);
        let shifted: Vec<String> = (0..KERNEL_LEN)
            .map(|j| {
                let at = g.ints("shift", &(0..t).map(|i| (i + j * d) as i64).collect::<Vec<_>>());
                g.op("Gather", &[&padded, &at], vec![Attr::Int("axis", 2)]) // [N, C, T]
            })
            .collect();
        let mut alpha = g.op("Neg", &[&shifted[0]], vec![]);
        for s in &shifted[1..] {
            alpha = g.op("Sub", &[&alpha, s], vec![]);
        }
        let stacked: Vec<String> = shifted.iter().map(|s| g.op("Unsqueeze", &[s, &axis2], vec![])).collect();
        let refs: Vec<&str> = stacked.iter().map(String::as_str).collect();
        let stack = g.op("Concat", &refs, vec![Attr::Int("axis", 2)]); // [N, C, 9, T]
        let mut pick = |pos: usize| {
            let at = g.ints("kernel_tap", &kernels.iter().map(|k| k[pos] as i64).collect::<Vec<_>>());
            g.op("Gather", &[&stack, &at], vec![Attr::Int("axis", 2)]) // [N, C, 84, T]
        };
        let (a, b, cc) = (pick(0), pick(1), pick(2));
        let ab = g.op("Add", &[&a, &b], vec![]);
        let abc = g.op("Add", &[&ab, &cc], vec![]);
        let tripled = g.op("Mul", &[&three, &abc], vec![]);
        let alpha4 = g.op("Unsqueeze", &[&alpha, &axis2], vec![]);
        let per_channel = g.op("Add", &[&alpha4, &tripled], vec![]); // [N, C, 84, T]
                                                                     // Σ over each pair's channels in its order: position q's channel picked by a 0/1 mask
                                                                     // (one non-zero term, so the runtime's summation order cannot change it), then added.
        let combos = &tr.channels[di * N_KERNELS..(di + 1) * N_KERNELS];
        let longest = combos.iter().map(Vec::len).max().unwrap_or(0);
        let mut response: Option<String> = None;
        for q in 0..longest {
            let mut mask = vec![0f32; c * N_KERNELS];
            for (k, chans) in combos.iter().enumerate() {
                if let Some(&ch) = chans.get(q) {
                    mask[ch * N_KERNELS + k] = 1.0;
                }
            }
            let mask = g.floats("channel_mask", &[c, N_KERNELS, 1], mask);
            let masked = g.op("Mul", &[&per_channel, &mask], vec![]);
            let picked = g.op("ReduceSum", &[&masked, &axis1], vec![Attr::Int("keepdims", 0)]); // [N, 84, T]
            response = Some(match response {
                None => picked,
                Some(sum) => g.op("Add", &[&sum, &picked], vec![]),
            });
        }
        let response = response.expect("every pair has a channel");
        // Proportion of positive values: (response > bias) counted, over the whole response or
        // its valid part by the kernel's parity, divided by that length (as an f32 division).
        let nb = tr.per_dilation[di];
        let biases = tr.biases[first_bias..first_bias + N_KERNELS * nb].to_vec();
        first_bias += N_KERNELS * nb;
        let biases = g.floats("ppv_bias", &[N_KERNELS, nb, 1], biases);
        let r4 = g.op("Unsqueeze", &[&response, &axis2], vec![]); // [N, 84, 1, T]
        let above = g.op("Greater", &[&r4, &biases], vec![]); // [N, 84, nb, T]
        let above = g.op("Cast", &[&above], vec![Attr::Int("to", FLOAT)]);
        let count = g.op("ReduceSum", &[&above, &axis3], vec![Attr::Int("keepdims", 0)]); // [N, 84, nb]
        let full_len = g.scalar("steps", t as f32);
        let full = g.op("Div", &[&count, &full_len], vec![]);
        // Half the kernels of every dilation read only the valid part (when there is one).
        let ppv = if t > 2 * pad {
            let (starts, ends) = (g.ints("start", &[pad as i64]), g.ints("end", &[(t - pad) as i64]));
            let part = g.op("Slice", &[&above, &starts, &ends, &axis3], vec![]);
            let count = g.op("ReduceSum", &[&part, &axis3], vec![Attr::Int("keepdims", 0)]);
            let part_len = g.scalar("valid_steps", (t - 2 * pad) as f32);
            let valid = g.op("Div", &[&count, &part_len], vec![]);
            // x·1 + y·0 is x exactly: the mask chooses without rounding.
            let whole: Vec<f32> = (0..N_KERNELS).map(|k| ((di + k) % 2 == 0) as u8 as f32).collect();
            let rest: Vec<f32> = whole.iter().map(|w| 1.0 - w).collect();
            let (whole, rest) = (g.floats("whole_mask", &[N_KERNELS, 1], whole), g.floats("valid_mask", &[N_KERNELS, 1], rest));
            let a = g.op("Mul", &[&full, &whole], vec![]);
            let b = g.op("Mul", &[&valid, &rest], vec![]);
            g.op("Add", &[&a, &b], vec![])
        } else {
            full
        };
        blocks.push(reshape(g, &ppv, &[0, (N_KERNELS * nb) as i64]));
    }
    let refs: Vec<&str> = blocks.iter().map(String::as_str).collect();
    g.op("Concat", &refs, vec![Attr::Int("axis", 1)])
}

/// A linear head's outputs `[N, outputs]` in f64, rounded as the head rounds.
fn linear_head(g: &mut Graph, features: &str, h: &LinearParts) -> String {
    let p = h.mean.len();
    let bias = g.doubles("head_bias", &[h.outputs], h.bias.clone());
    match h.arithmetic {
        HeadArithmetic::F64 => {
            let wide = g.op("Cast", &[features], vec![Attr::Int("to", DOUBLE)]);
            let mean = g.doubles("feature_mean", &[p], h.mean.clone());
            let scale = g.doubles("feature_scale", &[p], h.scale.clone());
            let centred = g.op("Sub", &[&wide, &mean], vec![]);
            let z = g.op("Div", &[&centred, &scale], vec![]);
            let w = g.doubles("head_w", &[p, h.outputs], h.weights.clone());
            let y = g.op("MatMul", &[&z, &w], vec![]);
            g.op("Add", &[&y, &bias], vec![])
        }
        HeadArithmetic::F32Products => {
            let narrow = |v: &[f64]| v.iter().map(|&x| x as f32).collect::<Vec<_>>();
            let mean = g.floats("feature_mean", &[p], narrow(&h.mean));
            let scale = g.floats("feature_scale", &[p], narrow(&h.scale));
            let centred = g.op("Sub", &[features, &mean], vec![]);
            let z = g.op("Div", &[&centred, &scale], vec![]);
            let axis2 = g.ints("axis2", &[2]);
            let z = g.op("Unsqueeze", &[&z, &axis2], vec![]); // [N, F, 1]
            let w = g.floats("head_w", &[p, h.outputs], narrow(&h.weights));
            let products = g.op("Mul", &[&z, &w], vec![]); // [N, F, outputs], each rounded to f32
            let products = g.op("Cast", &[&products], vec![Attr::Int("to", DOUBLE)]);
            let axis1 = g.ints("axis1", &[1]);
            let sum = g.op("ReduceSum", &[&products, &axis1], vec![Attr::Int("keepdims", 0)]);
            g.op("Add", &[&bias, &sum], vec![])
        }
    }
}
