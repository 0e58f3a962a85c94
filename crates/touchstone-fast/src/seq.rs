//! Fast paths of the convolutional and recurrent models — the TCN, the CNN-RNN (LSTM or GRU)
//! and the stiffness nets (CNN, CNN-LSTM, CNN-BiLSTM) — from layers the fusion encoders share:
//! [`Conv`] (1-D or 2-D, BatchNorm folded in, run as an im2col product on the tiled matmul),
//! [`Rnn`] (LSTM or GRU: all input projections in one product, then one cell per step with the
//! recurrent product along the contiguous gate rows) and dense layers.

use super::{folded_batch_norm, madd, param, resize, Dense, Kernels, Packed, LANES};
use burn::nn::activation::Activation;
use burn::nn::conv::{Conv1d, Conv2d};
use burn::nn::{BatchNorm, Gru, Lstm, PaddingConfig1d, PaddingConfig2d};
use touchstone_nn::stiffness::Recurrence;
use touchstone_nn::tcn::Recurrent;
use touchstone_nn::Classifier;
use touchstone_nn::{ModelError, Result};

/// A feature-major activation `[rows][tp]`: `len` real columns, `tp` = `len` rounded up to 16.
/// Columns past `len` hold leftovers and are never read back.
#[derive(Debug, Clone, Default)]
pub(super) struct Feat {
    pub(super) v: Vec<f32>,
    pub(super) rows: usize,
    pub(super) len: usize,
    pub(super) tp: usize,
}

impl Feat {
    pub(super) fn shape(&mut self, rows: usize, len: usize) {
        self.rows = rows;
        self.len = len;
        self.tp = len.max(1).div_ceil(LANES) * LANES;
        resize(&mut self.v, rows * self.tp);
    }

    /// The first `len` steps of the given channels (all with `None`) of a row-major `[T][c]`
    /// sample.
    pub(super) fn load(&mut self, x: &[f32], c: usize, channels: Option<&[usize]>, len: usize) {
        let rows = channels.map_or(c, |ch| ch.len());
        self.shape(rows, len);
        let tp = self.tp;
        for r in 0..rows {
            let ch = channels.map_or(r, |chs| chs[r]);
            for (t, v) in self.v[r * tp..r * tp + len].iter_mut().enumerate() {
                *v = x[t * c + ch];
            }
        }
    }

    pub(super) fn row(&self, r: usize) -> &[f32] {
        &self.v[r * self.tp..r * self.tp + self.len]
    }

    /// Each row's mean over the real columns.
    pub(super) fn mean_into(&self, out: &mut Vec<f32>) {
        out.clear();
        let n = self.len.max(1) as f32;
        out.extend((0..self.rows).map(|r| self.row(r).iter().sum::<f32>() / n));
    }
}

/// A convolution's working buffers: the im2col matrix and one zero-padded input line split
/// into its stride phases.
#[derive(Debug, Clone, Default)]
pub(super) struct ConvScratch {
    col: Feat,
    phases: Vec<f32>,
}

/// Zero padding of one axis: burn's `Same` rule (its arithmetic, dilation ignored as burn
/// does) or explicit (start, end).
#[derive(Debug, Clone, Copy)]
enum Pad {
    Same,
    Explicit(usize, usize),
}

impl Pad {
    fn of(self, size: usize, k: usize, stride: usize) -> (usize, usize) {
        match self {
            Pad::Explicit(a, b) => (a, b),
            Pad::Same => {
                let out = size.div_ceil(stride);
                let total = if out > 0 { ((out - 1) * stride + k).saturating_sub(size) } else { 0 };
                (total / 2, total - total / 2)
            }
        }
    }
}

/// A convolution over `[c_in][H·W]` (1-D: H = 1) as `im2col · W`, W `[c_in·kh·kw][c_out]`, an
/// inference-mode BatchNorm folded into W and the bias, and an optional ReLU.
#[derive(Debug, Clone)]
pub(super) struct Conv {
    w: Packed,
    c_in: usize,
    k: [usize; 2],
    stride: [usize; 2],
    dilation: [usize; 2],
    pad: [Pad; 2],
    relu: bool,
}

impl Conv {
    pub(super) fn conv1d(c: &Conv1d, bn: Option<&BatchNorm>, relu: bool) -> Result<Conv> {
        let pad = match c.padding {
            PaddingConfig1d::Same => Pad::Same,
            PaddingConfig1d::Valid => Pad::Explicit(0, 0),
            PaddingConfig1d::Explicit(a, b) => Pad::Explicit(a, b),
        };
        Self::build(
            &param(&c.weight),
            c.weight.val().dims()[..2].try_into().expect("2"),
            [1, c.kernel_size],
            c.groups,
            c.bias.as_ref().map(param),
            bn,
            relu,
            [1, c.stride],
            [1, c.dilation],
            [Pad::Explicit(0, 0), pad],
        )
    }

    pub(super) fn conv2d(c: &Conv2d, bn: Option<&BatchNorm>, relu: bool) -> Result<Conv> {
        let pad = match c.padding {
            PaddingConfig2d::Same => [Pad::Same, Pad::Same],
            PaddingConfig2d::Valid => [Pad::Explicit(0, 0), Pad::Explicit(0, 0)],
            PaddingConfig2d::Explicit(top, left, bottom, right) => [Pad::Explicit(top, bottom), Pad::Explicit(left, right)],
        };
        Self::build(
            &param(&c.weight),
            c.weight.val().dims()[..2].try_into().expect("2"),
            c.kernel_size,
            c.groups,
            c.bias.as_ref().map(param),
            bn,
            relu,
            c.stride,
            c.dilation,
            pad,
        )
    }

    #[allow(clippy::too_many_arguments)]
    fn build(
        w: &[f32],
        [c_out, c_in]: [usize; 2],
        k: [usize; 2],
        groups: usize,
        bias: Option<Vec<f32>>,
        bn: Option<&BatchNorm>,
        relu: bool,
        stride: [usize; 2],
        dilation: [usize; 2],
        pad: [Pad; 2],
    ) -> Result<Conv> {
        if groups != 1 {
            return Err(ModelError::Invalid("the fast path covers ungrouped convolutions only".into()));
        }
        let taps = k[0] * k[1];
        let n_in = c_in * taps;
        // burn's weight [c_out][c_in][kh][kw] → [(ci, a, b)][c_out].
        let mut dense = Dense { w: vec![0.0; n_in * c_out], b: bias.unwrap_or_else(|| vec![0.0; c_out]), n_in, n_out: c_out };
        for o in 0..c_out {
            for i in 0..n_in {
                dense.w[i * c_out + o] = w[o * n_in + i];
            }
        }
        if let Some(bn) = bn {
            let (scale, shift) = folded_batch_norm(bn);
            for i in 0..n_in {
                for o in 0..c_out {
                    dense.w[i * c_out + o] *= scale[o];
                }
            }
            for o in 0..c_out {
                dense.b[o] = dense.b[o] * scale[o] + shift[o];
            }
        }
        Ok(Conv { w: Packed::new(&dense), c_in, k, stride, dilation, pad, relu })
    }

    pub(super) fn c_out(&self) -> usize {
        self.w.n_out
    }

    /// Output size along one axis of `size` inputs (0 when the kernel does not fit).
    fn out_size(&self, axis: usize, size: usize) -> usize {
        let (a, b) = self.pad[axis].of(size, self.k[axis], self.stride[axis]);
        let span = self.dilation[axis] * (self.k[axis] - 1) + 1;
        if size + a + b < span {
            0
        } else {
            (size + a + b - span) / self.stride[axis] + 1
        }
    }

    /// `x` (`[c_in][h·w]`) → `y` (`[c_out][ho·wo]`); returns `(ho, wo)`.
    pub(super) fn forward(&self, k: Kernels, x: &Feat, (h, w): (usize, usize), scratch: &mut ConvScratch, y: &mut Feat) -> (usize, usize) {
        debug_assert_eq!((x.rows, x.len), (self.c_in, h * w));
        let (ho, wo) = (self.out_size(0, h), self.out_size(1, w));
        let (top, _) = self.pad[0].of(h, self.k[0], self.stride[0]);
        let (left, right) = self.pad[1].of(w, self.k[1], self.stride[1]);
        let col = &mut scratch.col;
        col.shape(self.w.n_in, ho * wo);
        y.shape(self.c_out(), ho * wo);
        let tp = col.tp;
        let s = self.stride[1];
        let span = (w + left + right).div_ceil(s) + self.k[1] * self.dilation[1] / s + 1;
        scratch.phases.clear();
        scratch.phases.resize(s * span, 0.0);
        for ci in 0..self.c_in {
            let src = x.row(ci);
            for a in 0..self.k[0] {
                for oy in 0..ho {
                    let iy = (oy * self.stride[0] + a * self.dilation[0]) as isize - top as isize;
                    let line = (iy >= 0 && (iy as usize) < h).then(|| &src[iy as usize * w..(iy as usize + 1) * w]);
                    // Tap b's values for this output row go to im2col row r0 + b, columns oy·wo...
                    let r0 = (ci * self.k[0] + a) * self.k[1];
                    self.line_taps(line, left, wo, &mut scratch.phases, span, &mut col.v[r0 * tp + oy * wo..], tp);
                }
            }
        }
        // SAFETY: `k` was chosen for this CPU's features.
        unsafe { (k.matmul)(&scratch.col.v, &self.w, &mut y.v, y.tp) };
        if self.relu {
            relu(&mut y.v);
        }
        (ho, wo)
    }

    /// One input line's `wo` outputs for every horizontal tap b, into `dst[b · tp..][..wo]`
    /// (`None`: the line is vertical zero padding).
    ///
    /// Stride 1: each tap is the line itself, shifted, between zero margins. Stride s: the line,
    /// zero-padded on both sides, is split into its s phases (phase p holds padded[p],
    /// padded[p + s], ...), and tap b reads phase (b·dil) mod s from offset (b·dil) / s, one
    /// contiguous run — no index arithmetic per element.
    #[allow(clippy::too_many_arguments)]
    fn line_taps(&self, line: Option<&[f32]>, left: usize, wo: usize, phases: &mut [f32], span: usize, dst: &mut [f32], tp: usize) {
        let (s, dil) = (self.stride[1], self.dilation[1]);
        let tap = |b: usize| b * tp..b * tp + wo;
        let Some(line) = line else {
            (0..self.k[1]).for_each(|b| dst[tap(b)].fill(0.0));
            return;
        };
        let w = line.len();
        if s == 1 {
            for b in 0..self.k[1] {
                let out = &mut dst[tap(b)];
                let off = (b * dil) as isize - left as isize;
                let lo = (-off).clamp(0, wo as isize) as usize;
                let hi = (w as isize - off).clamp(lo as isize, wo as isize) as usize;
                out[..lo].fill(0.0);
                out[hi..].fill(0.0);
                if hi > lo {
                    let first = (lo as isize + off) as usize;
                    out[lo..hi].copy_from_slice(&line[first..first + (hi - lo)]);
                }
            }
            return;
        }
        phases.fill(0.0);
        for p in 0..s {
            // The first input j with (j + left) ≡ p (mod s), then every s-th.
            let j0 = (p + s - left % s) % s;
            let base = p * span + (j0 + left) / s;
            let n = if j0 < w { (w - j0).div_ceil(s) } else { 0 };
            for (d, &v) in phases[base..base + n].iter_mut().zip(line[j0.min(w)..].iter().step_by(s)) {
                *d = v;
            }
        }
        for b in 0..self.k[1] {
            let (p, q0) = ((b * dil) % s, (b * dil) / s);
            dst[tap(b)].copy_from_slice(&phases[p * span + q0..p * span + q0 + wo]);
        }
    }

    /// A 1-D convolution over `x`'s `len` steps.
    pub(super) fn forward_1d(&self, k: Kernels, x: &Feat, scratch: &mut ConvScratch, y: &mut Feat) {
        self.forward(k, x, (1, x.len), scratch, y);
    }
}

pub(super) fn relu(v: &mut [f32]) {
    for x in v.iter_mut() {
        *x = if *x > 0.0 { *x } else { 0.0 };
    }
}

/// A dense layer and whether ReLU follows.
#[derive(Debug, Clone)]
pub(super) struct Fc {
    pub(super) l: Dense,
    pub(super) relu: bool,
}

impl Fc {
    pub(super) fn new(l: &burn::nn::Linear, relu: bool) -> Fc {
        Fc { l: Dense::from(l), relu }
    }

    pub(super) fn forward(&self, k: Kernels, x: &[f32], out: &mut Vec<f32>) {
        resize(out, self.l.n_out);
        // SAFETY: `k` was chosen for this CPU's features.
        unsafe { (k.dense)(&self.l, x, out) };
        if self.relu {
            relu(out);
        }
    }
}

/// A chain of dense layers on the vector in `a`, ping-ponging with `b`; the result ends in `a`.
pub(super) fn mlp(k: Kernels, layers: &[Fc], a: &mut Vec<f32>, b: &mut Vec<f32>) {
    for l in layers {
        l.forward(k, a, b);
        std::mem::swap(a, b);
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Cell {
    Lstm,
    Gru,
}

/// An LSTM (gates i, f, g, o) or a GRU with burn's default `reset_after` (z, r, n): the input
/// layer `[F][G·H]` carries the input biases (and, for the LSTM, the hidden ones too, as they
/// are only ever added); the hidden layer `[H][G·H]` carries the GRU's hidden biases, which its
/// reset gate scales.
#[derive(Debug, Clone)]
pub(super) struct Rnn {
    cell: Cell,
    input: Packed,
    hidden: Dense,
    h: usize,
}

/// An RNN's per-call buffers.
#[derive(Debug, Clone, Default)]
pub(super) struct RnnScratch {
    pre: Feat,
    xi: Vec<f32>,
    hh: Vec<f32>,
    pub(super) h: Vec<f32>,
    c: Vec<f32>,
}

fn is_sigmoid(a: &Activation) -> bool {
    matches!(a, Activation::Sigmoid(_))
}

fn is_tanh(a: &Activation) -> bool {
    matches!(a, Activation::Tanh(_))
}

/// Gate controllers' transforms side by side: `[n_in][G·H]` and the summed biases.
fn gates_side_by_side(parts: &[&burn::nn::Linear]) -> Dense {
    let ds: Vec<Dense> = parts.iter().map(|l| Dense::from(l)).collect();
    let (n_in, h) = (ds[0].n_in, ds[0].n_out);
    let mut w = Vec::with_capacity(n_in * h * ds.len());
    for i in 0..n_in {
        for d in &ds {
            w.extend_from_slice(&d.w[i * h..(i + 1) * h]);
        }
    }
    Dense { w, b: ds.iter().flat_map(|d| d.b.iter().copied()).collect(), n_in, n_out: h * ds.len() }
}

impl Rnn {
    pub(super) fn lstm(l: &Lstm) -> Result<Rnn> {
        let plain = !l.input_forget
            && l.clip.is_none()
            && l.batch_first
            && is_sigmoid(&l.gate_activation)
            && is_tanh(&l.cell_activation)
            && is_tanh(&l.hidden_activation);
        let forget =
            l.forget_gate.as_ref().filter(|_| plain).ok_or_else(|| {
                ModelError::Invalid("the fast path covers the standard LSTM (sigmoid gates, tanh, no clipping, a forget gate)".into())
            })?;
        let gates = [&l.input_gate, forget, &l.cell_gate, &l.output_gate];
        let mut input = gates_side_by_side(&gates.map(|g| &g.input_transform));
        let mut hidden = gates_side_by_side(&gates.map(|g| &g.hidden_transform));
        for (bi, bh) in input.b.iter_mut().zip(hidden.b.iter_mut()) {
            *bi += std::mem::take(bh);
        }
        Ok(Rnn { cell: Cell::Lstm, h: l.d_hidden, input: Packed::new(&input), hidden })
    }

    pub(super) fn gru(g: &Gru) -> Result<Rnn> {
        if !g.reset_after || g.clip.is_some() || !is_sigmoid(&g.gate_activation) || !is_tanh(&g.hidden_activation) {
            return Err(ModelError::Invalid("the fast path covers the standard GRU (reset after, sigmoid gates, tanh, no clipping)".into()));
        }
        let gates = [&g.update_gate, &g.reset_gate, &g.new_gate];
        Ok(Rnn {
            cell: Cell::Gru,
            h: g.d_hidden,
            input: Packed::new(&gates_side_by_side(&gates.map(|c| &c.input_transform))),
            hidden: gates_side_by_side(&gates.map(|c| &c.hidden_transform)),
        })
    }

    /// Runs over `x`'s `len` steps (`[F][tp]`), forwards or backwards from the zero state; the
    /// hidden state after each step lands in `out` (`[H][tp]`, by step index) when given. The
    /// final hidden state is left in `s.h`.
    pub(super) fn run(&self, k: Kernels, x: &Feat, reverse: bool, s: &mut RnnScratch, mut out: Option<&mut Feat>) {
        let (g, h) = (self.input.n_out, self.h);
        s.pre.shape(g, x.len);
        // SAFETY (every kernel call): `k` was chosen for this CPU's features.
        unsafe { (k.matmul)(&x.v, &self.input, &mut s.pre.v, s.pre.tp) };
        for buf in [&mut s.h, &mut s.c] {
            buf.clear();
            buf.resize(h, 0.0);
        }
        resize(&mut s.xi, g);
        resize(&mut s.hh, g);
        if let Some(o) = out.as_deref_mut() {
            o.shape(h, x.len);
        }
        let tp = s.pre.tp;
        for step in 0..x.len {
            let t = if reverse { x.len - 1 - step } else { step };
            for (r, v) in s.xi.iter_mut().enumerate() {
                *v = s.pre.v[r * tp + t];
            }
            unsafe {
                (k.dense)(&self.hidden, &s.h, &mut s.hh);
                match self.cell {
                    Cell::Lstm => (k.lstm_cell)(&s.xi, &s.hh, &mut s.c, &mut s.h),
                    Cell::Gru => (k.gru_cell)(&s.xi, &s.hh, &mut s.h),
                }
            }
            if let Some(o) = out.as_deref_mut() {
                let otp = o.tp;
                for (r, &v) in s.h.iter().enumerate() {
                    o.v[r * otp + t] = v;
                }
            }
        }
    }
}

#[inline(always)]
fn sigmoid<const FMA: bool>(x: f32) -> f32 {
    1.0 / (1.0 + super::exp::<FMA>(-x))
}

#[inline(always)]
fn tanh<const FMA: bool>(x: f32) -> f32 {
    // 1 − 2 / (e^2x + 1): exact at both ends (exp saturates, no inf / inf), ~1e-7 absolute near 0.
    1.0 - 2.0 / (super::exp::<FMA>(2.0 * x) + 1.0)
}

/// One LSTM step: `xi + hh` are the gates' pre-activations (i, f, g, o). Sixteen units at a
/// time in fixed-size lanes, so the exponentials and divisions vectorise whole.
#[inline(always)]
pub(super) fn lstm_cell_t<const FMA: bool>(xi: &[f32], hh: &[f32], c: &mut [f32], h: &mut [f32]) {
    let n = h.len();
    let lanes = |v: &[f32], gate: usize, j0: usize| -> [f32; LANES] { v[gate * n + j0..gate * n + j0 + LANES].try_into().expect("16 units") };
    let full = n / LANES * LANES;
    for j0 in (0..full).step_by(LANES) {
        let (xs, hs) = ([0, 1, 2, 3].map(|g| lanes(xi, g, j0)), [0, 1, 2, 3].map(|g| lanes(hh, g, j0)));
        let cj: &mut [f32; LANES] = (&mut c[j0..j0 + LANES]).try_into().expect("16 units");
        let hj: &mut [f32; LANES] = (&mut h[j0..j0 + LANES]).try_into().expect("16 units");
        for l in 0..LANES {
            let i = sigmoid::<FMA>(xs[0][l] + hs[0][l]);
            let f = sigmoid::<FMA>(xs[1][l] + hs[1][l]);
            let g = tanh::<FMA>(xs[2][l] + hs[2][l]);
            let o = sigmoid::<FMA>(xs[3][l] + hs[3][l]);
            cj[l] = madd::<FMA>(f, cj[l], i * g);
            hj[l] = o * tanh::<FMA>(cj[l]);
        }
    }
    for j in full..n {
        let i = sigmoid::<FMA>(xi[j] + hh[j]);
        let f = sigmoid::<FMA>(xi[n + j] + hh[n + j]);
        let g = tanh::<FMA>(xi[2 * n + j] + hh[2 * n + j]);
        let o = sigmoid::<FMA>(xi[3 * n + j] + hh[3 * n + j]);
        c[j] = madd::<FMA>(f, c[j], i * g);
        h[j] = o * tanh::<FMA>(c[j]);
    }
}

/// One GRU step (reset after): z = σ(xz + hz), r = σ(xr + hr), n = tanh(xn + r·hn),
/// h = (1 − z)·n + z·h; sixteen units at a time, as the LSTM cell.
#[inline(always)]
pub(super) fn gru_cell_t<const FMA: bool>(xi: &[f32], hh: &[f32], h: &mut [f32]) {
    #[inline(always)]
    fn unit<const FMA: bool>(xz: f32, hz: f32, xr: f32, hr: f32, xn: f32, hn: f32, h: f32) -> f32 {
        let z = sigmoid::<FMA>(xz + hz);
        let r = sigmoid::<FMA>(xr + hr);
        let cand = tanh::<FMA>(madd::<FMA>(r, hn, xn));
        madd::<FMA>(z, h - cand, cand)
    }
    let n = h.len();
    let lanes = |v: &[f32], gate: usize, j0: usize| -> [f32; LANES] { v[gate * n + j0..gate * n + j0 + LANES].try_into().expect("16 units") };
    let full = n / LANES * LANES;
    for j0 in (0..full).step_by(LANES) {
        let (xs, hs) = ([0, 1, 2].map(|g| lanes(xi, g, j0)), [0, 1, 2].map(|g| lanes(hh, g, j0)));
        let hj: &mut [f32; LANES] = (&mut h[j0..j0 + LANES]).try_into().expect("16 units");
        for l in 0..LANES {
            hj[l] = unit::<FMA>(xs[0][l], hs[0][l], xs[1][l], hs[1][l], xs[2][l], hs[2][l], hj[l]);
        }
    }
    for j in full..n {
        h[j] = unit::<FMA>(xi[j], hh[j], xi[n + j], hh[n + j], xi[2 * n + j], hh[2 * n + j], h[j]);
    }
}

/// What follows the convolutions of a [`FastSeq`].
#[derive(Debug, Clone)]
enum Tail {
    /// Mean over the real steps (TCN: masked mean; CNN: global average pooling).
    Mean,
    /// Recurrent layers in a stack, read at the last step.
    Stacked(Vec<Rnn>),
    /// A bidirectional LSTM: both directions' final states, side by side.
    Bidirectional(Rnn, Rnn),
    /// Every output row, in order (the spectrogram CNN: filter, bin, frame as burn flattens).
    Flatten,
}

/// A TCN block's convolutions: `relu(relu(conv2(relu(conv1(x)))) + skip(x))`.
#[derive(Debug, Clone)]
struct Residual {
    conv1: Conv,
    conv2: Conv,
    skip: Option<Conv>,
}

#[derive(Debug, Clone, Default)]
struct SeqScratch {
    x: Feat,
    a: Feat,
    b: Feat,
    res: Feat,
    col: ConvScratch,
    rnn: RnnScratch,
    seq: Feat,
    v1: Vec<f32>,
    v2: Vec<f32>,
}

/// The TCN, the CNN-RNN and the stiffness nets, ready for single-sample inference on the CPU.
/// They read any number of steps (their weights do not fix it).
#[derive(Debug, Clone)]
pub struct FastSeq {
    channels: usize,
    /// Plain convolutions, in order (CNN-RNN, stiffness nets).
    convs: Vec<Conv>,
    /// Residual blocks (TCN).
    blocks: Vec<Residual>,
    tail: Tail,
    head: Vec<Fc>,
    /// Whether only the real steps are run: true for the models that mask padding (TCN:
    /// causal, so the real steps never see the padding; CNN-RNN: padding zeroed, then read at the
    /// last real step), false for the stiffness nets, which see the zero padding as burn does.
    truncate: bool,
    /// The spectrogram CNN: each step's `sensors × bins` features are laid out as the image
    /// `[sensor][bin][frame]` and the convolutions run in 2-D.
    image: Option<(usize, usize)>,
    kernels: Kernels,
    scratch: SeqScratch,
}

impl FastSeq {
    /// The fast path of a TCN, CNN-RNN or stiffness net; other models have none (an error).
    pub fn from_classifier(net: &Classifier) -> Result<FastSeq> {
        let kernels = Kernels::for_this_cpu();
        let mut image = None;
        let (convs, blocks, tail, head, truncate) = match net {
            Classifier::Tcn(t) => {
                let blocks = t
                    .blocks
                    .iter()
                    .map(|b| {
                        Ok(Residual {
                            conv1: Conv::conv1d(&b.conv1, None, true)?,
                            conv2: Conv::conv1d(&b.conv2, None, true)?,
                            skip: b.skip.as_ref().map(|s| Conv::conv1d(s, None, false)).transpose()?,
                        })
                    })
                    .collect::<Result<Vec<_>>>()?;
                (Vec::new(), blocks, Tail::Mean, vec![Fc::new(&t.fc, true), Fc::new(&t.out, false)], true)
            }
            Classifier::CnnRnn(m) => {
                let convs = m.convs.iter().map(|c| Conv::conv1d(&c.conv, Some(&c.norm), true)).collect::<Result<Vec<_>>>()?;
                let rnn = match &m.rnn {
                    Recurrent::Lstm(l) => Rnn::lstm(l)?,
                    Recurrent::Gru(g) => Rnn::gru(g)?,
                };
                (convs, Vec::new(), Tail::Stacked(vec![rnn]), vec![Fc::new(&m.fc, true), Fc::new(&m.out, false)], true)
            }
            Classifier::Conv(m) => {
                let convs = m.convs.iter().map(|c| Conv::conv1d(&c.conv, Some(&c.norm), true)).collect::<Result<Vec<_>>>()?;
                let tail = match &m.recurrence {
                    None => Tail::Mean,
                    Some(Recurrence::Stacked(ls)) => Tail::Stacked(ls.iter().map(Rnn::lstm).collect::<Result<_>>()?),
                    Some(Recurrence::Bidirectional(bi)) => Tail::Bidirectional(Rnn::lstm(&bi.forward)?, Rnn::lstm(&bi.reverse)?),
                };
                let head = m.head.iter().map(|l| Fc::new(l, true)).chain([Fc::new(&m.out, false)]).collect();
                (convs, Vec::new(), tail, head, false)
            }
            Classifier::SpectrogramCnn(m) => {
                image = Some((m.sensors, m.bins));
                // BatchNorm follows the 1 × 1 mixing convolution: folded into it.
                let convs = vec![Conv::conv2d(&m.mix, Some(&m.norm), false)?, Conv::conv2d(&m.conv, None, true)?];
                (convs, Vec::new(), Tail::Flatten, vec![Fc::new(&m.out, false)], false)
            }
            _ => return Err(ModelError::Invalid("not a TCN, CNN-RNN, stiffness net or spectrogram CNN".into())),
        };
        let first = convs
            .first()
            .or(blocks.first().map(|b| &b.conv1))
            .map(|c| c.c_in)
            .ok_or_else(|| ModelError::Invalid("a network without convolutions".into()))?;
        let channels = image.map_or(first, |(sensors, bins)| sensors * bins);
        Ok(FastSeq { channels, convs, blocks, tail, head, truncate, image, kernels, scratch: SeqScratch::default() })
    }

    /// The instruction set its kernels use (`avx512`, `avx2` or `portable`).
    pub fn instruction_set(&self) -> &'static str {
        self.kernels.name
    }

    /// Raw outputs (logits, or a regressor's standardised value) of one standardised sample `x`
    /// (`[T * C]`, the first `valid` steps real).
    pub fn forward(&mut self, x: &[f32], valid: usize) -> &[f32] {
        assert!(!x.is_empty() && x.len().is_multiple_of(self.channels), "input is [T * C]");
        let k = self.kernels;
        let t = x.len() / self.channels;
        let len = if self.truncate { valid.clamp(1, t) } else { t };
        let s = &mut self.scratch;
        let mut cur = std::mem::take(&mut s.x);
        if let Some((sensors, bins)) = self.image {
            // Step f's feature (sensor i, bin b) → image row i, column b · frames + f.
            cur.shape(sensors, bins * t);
            let tp = cur.tp;
            for (f, step) in x.chunks_exact(self.channels).enumerate() {
                for (j, &v) in step.iter().enumerate() {
                    cur.v[(j / bins) * tp + (j % bins) * t + f] = v;
                }
            }
            let mut hw = (bins, t);
            for c in &self.convs {
                hw = c.forward(k, &cur, hw, &mut s.col, &mut s.a);
                std::mem::swap(&mut cur, &mut s.a);
            }
        } else {
            cur.load(x, self.channels, None, len);
            for c in &self.convs {
                c.forward_1d(k, &cur, &mut s.col, &mut s.a);
                std::mem::swap(&mut cur, &mut s.a);
            }
        }
        for b in &self.blocks {
            b.conv1.forward_1d(k, &cur, &mut s.col, &mut s.a);
            b.conv2.forward_1d(k, &s.a, &mut s.col, &mut s.b);
            let res = match &b.skip {
                Some(skip) => {
                    skip.forward_1d(k, &cur, &mut s.col, &mut s.res);
                    &s.res
                }
                None => &cur,
            };
            for r in 0..s.b.rows {
                let (tp, rtp) = (s.b.tp, res.tp);
                for t in 0..s.b.len {
                    let v = s.b.v[r * tp + t] + res.v[r * rtp + t];
                    s.b.v[r * tp + t] = if v > 0.0 { v } else { 0.0 };
                }
            }
            std::mem::swap(&mut cur, &mut s.b);
        }
        match &self.tail {
            Tail::Mean => cur.mean_into(&mut s.v1),
            Tail::Flatten => {
                s.v1.clear();
                for r in 0..cur.rows {
                    s.v1.extend_from_slice(cur.row(r));
                }
            }
            Tail::Stacked(layers) => {
                for (i, l) in layers.iter().enumerate() {
                    let last = i + 1 == layers.len();
                    l.run(k, &cur, false, &mut s.rnn, (!last).then_some(&mut s.seq));
                    if !last {
                        std::mem::swap(&mut cur, &mut s.seq);
                    }
                }
                s.v1.clear();
                s.v1.extend_from_slice(&s.rnn.h);
            }
            Tail::Bidirectional(fwd, bwd) => {
                fwd.run(k, &cur, false, &mut s.rnn, None);
                s.v1.clear();
                s.v1.extend_from_slice(&s.rnn.h);
                bwd.run(k, &cur, true, &mut s.rnn, None);
                s.v1.extend_from_slice(&s.rnn.h);
            }
        }
        s.x = cur;
        mlp(k, &self.head, &mut s.v1, &mut s.v2);
        &self.scratch.v1
    }
}
