//! The training step's kernel table (one set per instruction set) and the lane-wise pieces it
//! is built from: LayerNorm forward and backward, the weight-gradient outer products, GELU's
//! derivative and dropout application.

use super::*;

// ---- Per-sample passes, compiled once per instruction set ----

/// The heavy loops of a training step, each compiled for one instruction set. Separate
/// functions, as the inference kernels are: inlined into one large pass they were scheduled
/// badly (spills), up to 3× slower.
#[derive(Clone, Copy)]
pub(super) struct TrainKernels {
    pub(super) name: &'static str,
    pub(super) matmul: unsafe fn(&[f32], &Packed, &mut [f32], usize),
    #[allow(clippy::type_complexity)]
    pub(super) attn_fwd: unsafe fn(&[f32], &mut [f32], &mut [f32], &mut Vec<u16>, &mut Work, AttnShape, &Mask),
    #[allow(clippy::type_complexity)]
    pub(super) attn_bwd: unsafe fn(&[f32], &[f32], &[f32], &[f32], &[u16], &mut [f32], &mut Vec<f32>, AttnShape, &Mask),
    pub(super) ln_fwd: unsafe fn(&mut [f32], &mut Vec<f32>, &mut Vec<f32>, &[f32], &[f32], usize, usize),
    #[allow(clippy::type_complexity)]
    pub(super) ln_bwd: unsafe fn(&mut [f32], &[f32], &[f32], &[f32], &mut [f32], &mut [f32], usize, usize, usize),
    #[allow(clippy::type_complexity)]
    pub(super) outer: unsafe fn(&[f32], &[f32], usize, usize, usize, usize, &mut [f32], &mut [f32]),
    /// `g = mask · gelu(u)` and `gd = mask · gelu'(u)`: the forward keeps the derivative, so
    /// the backward neither recomputes the activations nor evaluates the derivative's
    /// erfc and exp.
    pub(super) gelu_fwd: unsafe fn(&[f32], &mut [f32], &mut [f32], &Mask),
    /// `g *= gd` (the derivative [`TrainKernels::gelu_fwd`] kept).
    pub(super) gelu_bwd: unsafe fn(&[f32], &mut [f32]),
    /// `y *= mask` (dropout, forward and backward).
    pub(super) mask: unsafe fn(&mut [f32], &Mask),
}

impl std::fmt::Debug for TrainKernels {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name)
    }
}

macro_rules! train_kernel_set {
    ($module:ident, $name:literal, $fma:literal, $width:literal, $inference:path $(, $features:literal)?) => {
        pub(super) mod $module {
            #![allow(clippy::too_many_arguments)]
            use super::{AttnShape, Mask, TrainKernels, Work};
            $(#[target_feature(enable = $features)])?
            /// # Safety
            /// The CPU must have this kernel set's instruction set: the dispatcher checks it at run time
            /// before it picks the set (the portable set needs nothing).
            unsafe fn attn_fwd(qkv: &[f32], ctx: &mut [f32], lse: &mut [f32], drop: &mut Vec<u16>, work: &mut Work, s: AttnShape, mask: &Mask) {
                super::attention_forward::<$fma, $width>(qkv, ctx, lse, drop, work, s, mask)
            }
            $(#[target_feature(enable = $features)])?
            /// # Safety
            /// The CPU must have this kernel set's instruction set: the dispatcher checks it at run time
            /// before it picks the set (the portable set needs nothing).
            unsafe fn attn_bwd(qkv: &[f32], ctx: &[f32], dctx: &[f32], lse: &[f32], drop: &[u16], dqkv: &mut [f32], kv: &mut Vec<f32>, s: AttnShape, mask: &Mask) {
                super::attention_backward::<$fma, $width>(qkv, ctx, dctx, lse, drop, dqkv, kv, s, mask)
            }
            $(#[target_feature(enable = $features)])?
            /// # Safety
            /// The CPU must have this kernel set's instruction set: the dispatcher checks it at run time
            /// before it picks the set (the portable set needs nothing).
            unsafe fn ln_fwd(h: &mut [f32], xhat: &mut Vec<f32>, rstd: &mut Vec<f32>, g: &[f32], b: &[f32], d: usize, tp: usize) {
                super::ln_forward::<$fma>(h, xhat, rstd, g, b, d, tp)
            }
            $(#[target_feature(enable = $features)])?
            /// # Safety
            /// The CPU must have this kernel set's instruction set: the dispatcher checks it at run time
            /// before it picks the set (the portable set needs nothing).
            unsafe fn ln_bwd(dy: &mut [f32], xhat: &[f32], rstd: &[f32], g: &[f32], dg: &mut [f32], db: &mut [f32], d: usize, tp: usize, tv: usize) {
                super::ln_backward::<$fma>(dy, xhat, rstd, g, dg, db, d, tp, tv)
            }
            $(#[target_feature(enable = $features)])?
            /// # Safety
            /// The CPU must have this kernel set's instruction set: the dispatcher checks it at run time
            /// before it picks the set (the portable set needs nothing).
            unsafe fn outer(x: &[f32], dy: &[f32], n_in: usize, n_out: usize, tp: usize, tv: usize, gw: &mut [f32], gb: &mut [f32]) {
                super::outer_acc::<$fma, $width>(x, dy, n_in, n_out, tp, tv, gw, gb)
            }
            $(#[target_feature(enable = $features)])?
            /// # Safety
            /// The CPU must have this kernel set's instruction set: the dispatcher checks it at run time
            /// before it picks the set (the portable set needs nothing).
            unsafe fn gelu_fwd(u: &[f32], g: &mut [f32], gd: &mut [f32], mask: &Mask) {
                for ((g, gd), &u) in g.iter_mut().zip(gd.iter_mut()).zip(u) {
                    (*g, *gd) = super::gelu_and_grad::<$fma>(u);
                }
                if mask.on {
                    for (i, (g, gd)) in g.iter_mut().zip(gd.iter_mut()).enumerate() {
                        let f = mask.factor(i as u32);
                        *g *= f;
                        *gd *= f;
                    }
                }
            }
            $(#[target_feature(enable = $features)])?
            /// # Safety
            /// The CPU must have this kernel set's instruction set: the dispatcher checks it at run time
            /// before it picks the set (the portable set needs nothing).
            unsafe fn gelu_bwd(gd: &[f32], g: &mut [f32]) {
                for (g, &gd) in g.iter_mut().zip(gd) {
                    *g *= gd;
                }
            }
            $(#[target_feature(enable = $features)])?
            /// # Safety
            /// The CPU must have this kernel set's instruction set: the dispatcher checks it at run time
            /// before it picks the set (the portable set needs nothing).
            unsafe fn mask(y: &mut [f32], m: &Mask) {
                super::apply_mask(y, m)
            }
            pub const SET: TrainKernels =
                TrainKernels { name: $name, matmul: $inference.matmul, attn_fwd, attn_bwd, ln_fwd, ln_bwd, outer, gelu_fwd, gelu_bwd, mask };
        }
    };
}

#[cfg(target_arch = "x86_64")]
train_kernel_set!(avx512, "avx512", true, 16, crate::avx512::SET, "avx512f,avx2,fma");
#[cfg(target_arch = "x86_64")]
train_kernel_set!(avx2, "avx2", true, 8, crate::avx2::SET, "avx2,fma");
train_kernel_set!(portable, "portable", false, 16, crate::portable::SET);

impl TrainKernels {
    pub(super) fn for_this_cpu() -> TrainKernels {
        match crate::Kernels::for_this_cpu().name {
            #[cfg(target_arch = "x86_64")]
            "avx512" => avx512::SET,
            #[cfg(target_arch = "x86_64")]
            "avx2" => avx2::SET,
            _ => portable::SET,
        }
    }
}

/// The 16 lanes of `s` from `at` (one bounds check for the lot, so the loops vectorise).
#[inline(always)]
pub(super) fn lanes(s: &[f32], at: usize) -> &[f32; LANES] {
    s[at..at + LANES].try_into().expect("16 lanes")
}

#[inline(always)]
pub(super) fn lanes_mut(s: &mut [f32], at: usize) -> &mut [f32; LANES] {
    lanes_w_mut::<LANES>(s, at)
}

/// `W` lanes of `s` from `at`: the attention kernels run 8 steps to a block on AVX2 (one
/// register; 16 would need twice the 16 registers it has) and 16 elsewhere.
#[inline(always)]
pub(super) fn lanes_w<const W: usize>(s: &[f32], at: usize) -> &[f32; W] {
    s[at..at + W].try_into().expect("W lanes")
}

#[inline(always)]
pub(super) fn lanes_w_mut<const W: usize>(s: &mut [f32], at: usize) -> &mut [f32; W] {
    (&mut s[at..at + W]).try_into().expect("W lanes")
}

/// d/dx GELU(x) = Φ(x) + x φ(x), with Φ from the same erf approximation as [`gelu`].
#[inline(always)]
pub(super) fn gelu_grad<const FMA: bool>(x: f32) -> f32 {
    let half_q = 0.5 / crate::erfc_denominator::<FMA>(x.abs());
    let cdf = if x > 0.0 { 1.0 - half_q } else { half_q };
    madd::<FMA>(x * 0.398_942_3 * mutation::keep(Term::GeluDensity), exp::<FMA>(-0.5 * x * x), cdf)
}

/// GELU and its derivative, as [`crate::gelu`] and [`gelu_grad`] compute them (same bits): both
/// start from the same erfc denominator of |x|, which the compiler evaluates once when both are
/// inlined here.
#[inline(always)]
pub(super) fn gelu_and_grad<const FMA: bool>(x: f32) -> (f32, f32) {
    (crate::gelu::<FMA>(x), gelu_grad::<FMA>(x))
}

/// LayerNorm over the features of every step, in place: `h` ← γ x̂ + β, keeping x̂ and 1/σ.
#[inline(always)]
pub(super) fn ln_forward<const FMA: bool>(h: &mut [f32], xhat: &mut Vec<f32>, rstd: &mut Vec<f32>, g: &[f32], b: &[f32], d: usize, tp: usize) {
    resize(xhat, d * tp);
    resize(rstd, tp);
    crate::layer_norm_t::<FMA>(h, g, b, d, tp, Some((xhat, rstd)))
}

/// LayerNorm's backward in place: `dy` ← dx = (1/σ)(ĝ − mean(ĝ) − x̂ mean(ĝ x̂)), ĝ = γ dy;
/// dγ += Σ dy x̂ and dβ += Σ dy over the first `tv` steps.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(super) fn ln_backward<const FMA: bool>(
    dy: &mut [f32],
    xhat: &[f32],
    rstd: &[f32],
    g: &[f32],
    dg: &mut [f32],
    db: &mut [f32],
    d: usize,
    tp: usize,
    tv: usize,
) {
    let (k1, k2) = (mutation::keep(Term::LayerNormMean), mutation::keep(Term::LayerNormProjection));
    let inv_d = 1.0 / d as f32;
    for t0 in (0..tv).step_by(LANES) {
        let (mut m1, mut m2) = ([0f32; LANES], [0f32; LANES]);
        for f in 0..d {
            let (y, xh, gf) = (lanes(dy, f * tp + t0), lanes(xhat, f * tp + t0), g[f]);
            let (mut sg, mut sb) = ([0f32; LANES], [0f32; LANES]);
            for l in 0..LANES {
                let gy = y[l] * gf;
                m1[l] += gy;
                m2[l] = madd::<FMA>(gy, xh[l], m2[l]);
                sg[l] = y[l] * xh[l];
                sb[l] = y[l];
            }
            dg[f] += sg.iter().sum::<f32>();
            db[f] += sb.iter().sum::<f32>();
        }
        for l in 0..LANES {
            m1[l] *= inv_d * k1;
            m2[l] *= inv_d * k2;
        }
        let r = *lanes(rstd, t0);
        for f in 0..d {
            let (xh, gf) = (*lanes(xhat, f * tp + t0), g[f]);
            let y = lanes_mut(dy, f * tp + t0);
            for l in 0..LANES {
                y[l] = r[l] * (y[l] * gf - m1[l] - xh[l] * m2[l]);
            }
        }
    }
}

/// Weight and bias gradients of a dense layer on feature-major buffers: `gw[i][o] += Σ_t
/// x[i][t] dy[o][t]`, `gb[o] += Σ_t dy[o][t]`, over the first `tv` steps (`dy` is zero past
/// the real steps).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(super) fn outer_acc<const FMA: bool, const W: usize>(
    x: &[f32],
    dy: &[f32],
    n_in: usize,
    n_out: usize,
    tp: usize,
    tv: usize,
    gw: &mut [f32],
    gb: &mut [f32],
) {
    for o in 0..n_out {
        let mut acc = [0f32; LANES];
        for t0 in (0..tv).step_by(LANES) {
            for l in 0..LANES {
                acc[l] += dy[o * tp + t0 + l];
            }
        }
        gb[o] += acc.iter().sum::<f32>();
    }
    #[cfg(target_arch = "x86_64")]
    if W == 8 {
        // SAFETY: W = 8 runs only in the AVX2 kernel set (see `train_kernel_set!`).
        unsafe { outer_avx2(x, dy, n_in, n_out, tp, tv, gw) };
        return;
    }
    #[cfg(target_arch = "x86_64")]
    if FMA && W == 16 {
        // SAFETY: FMA with W = 16 runs only in the AVX-512 kernel set (see `train_kernel_set!`).
        unsafe { outer_avx512(x, dy, n_in, n_out, tp, tv, gw) };
        return;
    }
    let mut i = 0;
    while i < n_in {
        let two_i = i + 1 < n_in;
        let mut o = 0;
        while o < n_out {
            let two_o = o + 1 < n_out;
            let mut acc = [[0f32; LANES]; 4];
            for t0 in (0..tv).step_by(LANES) {
                let x0 = lanes(x, i * tp + t0);
                let x1 = if two_i { lanes(x, (i + 1) * tp + t0) } else { x0 };
                let d0 = lanes(dy, o * tp + t0);
                let d1 = if two_o { lanes(dy, (o + 1) * tp + t0) } else { d0 };
                fma_lanes::<FMA, LANES>(&mut acc[0], x0, d0);
                fma_lanes::<FMA, LANES>(&mut acc[1], x0, d1);
                fma_lanes::<FMA, LANES>(&mut acc[2], x1, d0);
                fma_lanes::<FMA, LANES>(&mut acc[3], x1, d1);
            }
            gw[i * n_out + o] += acc[0].iter().sum::<f32>();
            if two_o {
                gw[i * n_out + o + 1] += acc[1].iter().sum::<f32>();
            }
            if two_i {
                gw[(i + 1) * n_out + o] += acc[2].iter().sum::<f32>();
                if two_o {
                    gw[(i + 1) * n_out + o + 1] += acc[3].iter().sum::<f32>();
                }
            }
            o += 2;
        }
        i += 2;
    }
}

/// [`outer_acc`]'s weight gradients on AVX2: tiles of 2 inputs × 4 outputs, 8 steps per
/// register, so eight accumulators and six loads feed eight multiply-adds (the FMA ports set
/// the pace). Written with intrinsics: LLVM vectorised the portable form of this tile across
/// the accumulators, with shuffles in the inner loop. Rows past the end repeat the last one
/// and are not written back.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
#[allow(clippy::too_many_arguments)]
///
/// # Safety
/// The CPU must have AVX2 and FMA (the caller's kernel set was picked for them); the slice
/// lengths are asserted.
pub(super) unsafe fn outer_avx2(x: &[f32], dy: &[f32], n_in: usize, n_out: usize, tp: usize, tv: usize, gw: &mut [f32]) {
    use std::arch::x86_64::*;
    assert!(tv.is_multiple_of(8) && n_in > 0 && n_out > 0 && x.len() >= (n_in - 1) * tp + tv && dy.len() >= (n_out - 1) * tp + tv);
    for i in (0..n_in).step_by(2) {
        let xr = [x.as_ptr().add(i * tp), x.as_ptr().add((i + 1).min(n_in - 1) * tp)];
        for o in (0..n_out).step_by(4) {
            let dr: [*const f32; 4] = std::array::from_fn(|r| dy.as_ptr().add((o + r).min(n_out - 1) * tp));
            let mut acc = [[_mm256_setzero_ps(); 4]; 2];
            for t0 in (0..tv).step_by(8) {
                let xa = _mm256_loadu_ps(xr[0].add(t0));
                let xb = _mm256_loadu_ps(xr[1].add(t0));
                for b in 0..4 {
                    let d = _mm256_loadu_ps(dr[b].add(t0));
                    acc[0][b] = _mm256_fmadd_ps(xa, d, acc[0][b]);
                    acc[1][b] = _mm256_fmadd_ps(xb, d, acc[1][b]);
                }
            }
            for (a, row) in acc.iter().enumerate().take(n_in - i) {
                for (b, v) in hsums_avx2(row).into_iter().enumerate().take(n_out - o) {
                    gw[(i + a) * n_out + o + b] += v;
                }
            }
        }
    }
}

/// The lane sums of `N` AVX2 registers: four at a time from one `hadd` tree (three `hadd`s and
/// one add for four sums), the rest one by one.
///
/// # Safety
/// The CPU must have AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
pub(super) unsafe fn hsums_avx2<const N: usize>(v: &[std::arch::x86_64::__m256; N]) -> [f32; N] {
    use std::arch::x86_64::*;
    let mut out = [0f32; N];
    let mut i = 0;
    while i + 4 <= N {
        // [v0 v0 v1 v1 | v0 v0 v1 v1] pairs, then [v0 v1 v2 v3 | v0 v1 v2 v3] quads: the two
        // halves added give the four sums.
        let h = _mm256_hadd_ps(_mm256_hadd_ps(v[i], v[i + 1]), _mm256_hadd_ps(v[i + 2], v[i + 3]));
        let s = _mm_add_ps(_mm256_castps256_ps128(h), _mm256_extractf128_ps::<1>(h));
        _mm_storeu_ps(out.as_mut_ptr().add(i), s);
        i += 4;
    }
    while i < N {
        let s = _mm_add_ps(_mm256_castps256_ps128(v[i]), _mm256_extractf128_ps::<1>(v[i]));
        let s = _mm_add_ps(s, _mm_movehl_ps(s, s));
        out[i] = _mm_cvtss_f32(_mm_add_ss(s, _mm_movehdup_ps(s)));
        i += 1;
    }
    out
}

/// [`outer_avx2`]'s tile on AVX-512: 2 inputs × 4 outputs, 16 steps per register. The portable
/// form compiled for AVX-512 kept its accumulators on the stack and ran lane by lane (scalar
/// multiply-adds and stores), 2.5× slower than the AVX2 tile on the same core.
///
/// # Safety
/// The CPU must have AVX-512F (the caller's kernel set was picked for it); the slice lengths
/// are asserted.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
pub(super) unsafe fn outer_avx512(x: &[f32], dy: &[f32], n_in: usize, n_out: usize, tp: usize, tv: usize, gw: &mut [f32]) {
    use std::arch::x86_64::*;
    assert!(tv.is_multiple_of(16) && n_in > 0 && n_out > 0 && x.len() >= (n_in - 1) * tp + tv && dy.len() >= (n_out - 1) * tp + tv);
    for i in (0..n_in).step_by(2) {
        let xr = [x.as_ptr().add(i * tp), x.as_ptr().add((i + 1).min(n_in - 1) * tp)];
        for o in (0..n_out).step_by(4) {
            let dr: [*const f32; 4] = std::array::from_fn(|r| dy.as_ptr().add((o + r).min(n_out - 1) * tp));
            let mut acc = [[_mm512_setzero_ps(); 4]; 2];
            for t0 in (0..tv).step_by(16) {
                let xa = _mm512_loadu_ps(xr[0].add(t0));
                let xb = _mm512_loadu_ps(xr[1].add(t0));
                for b in 0..4 {
                    let d = _mm512_loadu_ps(dr[b].add(t0));
                    acc[0][b] = _mm512_fmadd_ps(xa, d, acc[0][b]);
                    acc[1][b] = _mm512_fmadd_ps(xb, d, acc[1][b]);
                }
            }
            for (a, row) in acc.iter().enumerate().take(n_in - i) {
                for (b, &v) in row.iter().enumerate().take(n_out - o) {
                    gw[(i + a) * n_out + o + b] += _mm512_reduce_add_ps(v);
                }
            }
        }
    }
}

/// `a += x · y` lane-wise.
#[inline(always)]
pub(super) fn fma_lanes<const FMA: bool, const W: usize>(a: &mut [f32; W], x: &[f32; W], y: &[f32; W]) {
    for l in 0..W {
        a[l] = madd::<FMA>(x[l], y[l], a[l]);
    }
}

/// `y[i] *= mask(i)` over a feature-major buffer (index f · Tp + step).
#[inline(always)]
pub(super) fn apply_mask(y: &mut [f32], mask: &Mask) {
    if mask.on {
        for (i, v) in y.iter_mut().enumerate() {
            *v *= mask.factor(i as u32);
        }
    }
}
