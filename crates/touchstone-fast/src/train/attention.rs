//! Multi-head self-attention in training without a stored `[T, T]` matrix: the forward keeps each
//! query's log-sum-exp, the backward recomputes the weights (FlashAttention's scheme).

use super::*;

/// Two disjoint mutable ranges of the gradient vector: `[a, a + n)` and the rest from `b` on
/// (a bias always follows its weight in burn's order; `b > a`).
#[inline(always)]
pub(super) fn two_mut(g: &mut [f32], a: usize, b: usize, n: usize) -> (&mut [f32], &mut [f32]) {
    debug_assert!(b >= a + n);
    let (lo, hi) = g.split_at_mut(b);
    (&mut lo[a..a + n], hi)
}

/// Training attention forward: `ctx` `[d][Tp]` and each query's log-sum-exp `lse` `[heads][Tp]`
/// from feature-major `qkv`; the weights are dropped out by `mask` (index (h·T + i)·T + j).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(super) fn attention_forward<const FMA: bool, const W: usize>(
    qkv: &[f32],
    ctx: &mut [f32],
    lse: &mut [f32],
    drop: &mut Vec<u16>,
    work: &mut Work,
    s: AttnShape,
    mask: &Mask,
) {
    crate::with_head_size!(s.d / s.heads, attn_fwd::<FMA, W>(qkv, ctx, lse, drop, work, s, mask))
}

/// The head's keys and values key-major, `[valid][2 DK]`, so a key's features are contiguous.
#[inline(always)]
pub(super) fn pack_kv<const DK: usize>(qkv: &[f32], kv: &mut Vec<f32>, h: usize, d: usize, tp: usize, valid: usize) {
    resize(kv, valid * 2 * DK);
    for f in 0..DK {
        let (kr, vr) = ((d + h * DK + f) * tp, (2 * d + h * DK + f) * tp);
        for (j, row) in kv.chunks_exact_mut(2 * DK).enumerate() {
            row[f] = qkv[kr + j];
            row[DK + f] = qkv[vr + j];
        }
    }
}

/// 2^x for x ≤ 0, flushed to 0 below 2^-126 ([`exp2_near`] needs |x| ≤ 126).
#[inline(always)]
pub(super) fn exp2_neg<const FMA: bool>(x: f32) -> f32 {
    let x = if x > -126.0 { x } else { -126.0 };
    crate::exp2_near::<FMA>(x)
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(super) fn attn_fwd<const FMA: bool, const W: usize, const DK: usize>(
    qkv: &[f32],
    ctx: &mut [f32],
    lse: &mut [f32],
    drop: &mut Vec<u16>,
    work: &mut Work,
    s: AttnShape,
    mask: &Mask,
) {
    let AttnShape { t, tp, d, heads, valid, scale } = s;
    // Scores in base 2 (the queries carry log2 e); `lse` is kept in base 2 as well.
    let scale = scale * std::f32::consts::LOG2_E;
    // The kept weights as bits, one word per (head, query block, key), for the backward pass.
    let blocks = tp / W;
    if mask.on {
        drop.resize(heads * blocks * valid, 0);
    }
    for h in 0..heads {
        pack_kv::<DK>(qkv, &mut work.kv, h, d, tp, valid);
        let kv = &work.kv;
        // The inference kernel's score bound: every score of query i lies within ±|q_i| max_j |k_j|.
        let k_max = crate::haptr::key_norm_max::<DK>(kv);
        for q0 in (0..tp).step_by(W) {
            // The exponentials' shift: −max(0, b_i − 64) from the bound b_i when every bound
            // of the block allows one pass (2^(s + shift) stays in [2^-126, 2^64]), else
            // minus the scores' maximum (a first pass finds it).
            let (q, mut shift, widest) = crate::haptr::bounded_queries::<FMA, W, DK>(qkv, h * DK * tp + q0, tp, scale, k_max);
            let one_pass = widest <= crate::haptr::SCORE_BOUND;
            if !one_pass {
                let mut max = [f32::NEG_INFINITY; W];
                for row in kv.chunks_exact(2 * DK) {
                    let mut s = [0f32; W];
                    for f in 0..DK {
                        for l in 0..W {
                            s[l] = madd::<FMA>(q[f][l], row[f], s[l]);
                        }
                    }
                    for l in 0..W {
                        max[l] = if s[l] > max[l] { s[l] } else { max[l] };
                    }
                }
                for l in 0..W {
                    shift[l] = -max[l];
                }
            }
            let mut sum = [0f32; W];
            let mut acc = [[0f32; W]; DK];
            for (j, row) in kv.chunks_exact(2 * DK).enumerate() {
                let mut s = shift;
                for f in 0..DK {
                    for l in 0..W {
                        s[l] = madd::<FMA>(q[f][l], row[f], s[l]);
                    }
                }
                let mut e = [0f32; W];
                for l in 0..W {
                    e[l] = exp2_neg::<FMA>(s[l]);
                    sum[l] += e[l];
                }
                if mask.on {
                    // Queries along the lanes are consecutive elements (index (h T + j) Tp + i).
                    let (factor, bits) = mask.lanes::<FMA, W>(((h * t + j) * tp + q0) as u32);
                    for l in 0..W {
                        e[l] *= factor[l];
                    }
                    drop[(h * blocks + q0 / W) * valid + j] = bits;
                }
                for f in 0..DK {
                    for l in 0..W {
                        acc[f][l] = madd::<FMA>(e[l], row[DK + f], acc[f][l]);
                    }
                }
            }
            for (f, af) in acc.iter().enumerate() {
                let dst = lanes_w_mut::<W>(ctx, (h * DK + f) * tp + q0);
                for l in 0..W {
                    dst[l] = af[l] / sum[l];
                }
            }
            let dst = lanes_w_mut::<W>(lse, h * tp + q0);
            for l in 0..W {
                dst[l] = sum[l].log2() - shift[l];
            }
        }
    }
}

/// Training attention backward: from `dctx` to `dqkv` (overwritten). The weights are
/// recomputed from the scores and the stored log-sum-exp; with D_i = dO_i · O_i (which the
/// dropout leaves as it is), dS_ij = P_ij (m_ij dO_i · v_j − D_i). One pass with the queries
/// along the lanes gives dQ and keeps dS and the dropped weights; dK and dV are then dot
/// products along the queries.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(super) fn attention_backward<const FMA: bool, const W: usize>(
    qkv: &[f32],
    ctx: &[f32],
    dctx: &[f32],
    lse: &[f32],
    drop: &[u16],
    dqkv: &mut [f32],
    kv: &mut Vec<f32>,
    s: AttnShape,
    mask: &Mask,
) {
    crate::with_head_size!(s.d / s.heads, attn_bwd::<FMA, W>(qkv, ctx, dctx, lse, drop, dqkv, kv, s, mask))
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(super) fn attn_bwd<const FMA: bool, const W: usize, const DK: usize>(
    qkv: &[f32],
    ctx: &[f32],
    dctx: &[f32],
    lse: &[f32],
    drop: &[u16],
    dqkv: &mut [f32],
    scratch: &mut Vec<f32>,
    s: AttnShape,
    mask: &Mask,
) {
    // `t` is unused: the dropout bits came from the forward pass.
    let AttnShape { tp, d, heads, valid, scale, .. } = s;
    dqkv.iter_mut().for_each(|v| *v = 0.0);
    let tv = valid.div_ceil(W) * W;
    // Scores in base 2 as in the forward pass; the gradients are w.r.t. the natural scores.
    let scale2 = scale * std::f32::consts::LOG2_E;
    let jacobian = mutation::keep(Term::SoftmaxJacobian);
    // scratch: the head's keys and values `[valid][2 DK]`, then dS and the dropped weights
    // `[tv / W][valid][W]` each (block-major: query blocks, keys, W queries along the lanes),
    // then D `[tp]`.
    resize(scratch, valid * 2 * DK + 2 * valid * tv + tp);
    let (kv, rest) = scratch.split_at_mut(valid * 2 * DK);
    let (dss, rest) = rest.split_at_mut(valid * tv);
    let (pms, dsum) = rest.split_at_mut(valid * tv);
    for h in 0..heads {
        for q0 in (0..tp).step_by(W) {
            let ds = lanes_w_mut::<W>(dsum, q0);
            *ds = [0f32; W];
            for f in 0..DK {
                let (a, b) = (lanes_w::<W>(dctx, (h * DK + f) * tp + q0), lanes_w::<W>(ctx, (h * DK + f) * tp + q0));
                for l in 0..W {
                    ds[l] = madd::<FMA>(a[l], b[l], ds[l]);
                }
            }
            for v in ds.iter_mut() {
                *v *= jacobian;
            }
        }
        for f in 0..DK {
            let (kr, vr) = ((d + h * DK + f) * tp, (2 * d + h * DK + f) * tp);
            for (j, row) in kv.chunks_exact_mut(2 * DK).enumerate() {
                row[f] = qkv[kr + j];
                row[DK + f] = qkv[vr + j];
            }
        }
        // One pass over (query block, key): the weights again from the scores and the stored
        // log-sum-exp, dQ accumulated in registers, dS and the dropped weights kept for dK, dV.
        for q0 in (0..tv).step_by(W) {
            let (mut q, mut dout) = ([[0f32; W]; DK], [[0f32; W]; DK]);
            for f in 0..DK {
                let (src, dsrc) = (lanes_w::<W>(qkv, (h * DK + f) * tp + q0), lanes_w::<W>(dctx, (h * DK + f) * tp + q0));
                for l in 0..W {
                    q[f][l] = src[l] * scale2;
                    dout[f][l] = dsrc[l];
                }
            }
            let (lq, dq_sum) = (*lanes_w::<W>(lse, h * tp + q0), *lanes_w::<W>(dsum, q0));
            let mut dq = [[0f32; W]; DK];
            // AVX2 (W = 8) runs this pass from intrinsics, every other set from the loop below.
            let intrinsics = cfg!(target_arch = "x86_64") && W == 8;
            #[cfg(target_arch = "x86_64")]
            if intrinsics {
                let bits = &drop[if mask.on { (h * (tp / W) + q0 / W) * valid..(h * (tp / W) + q0 / W + 1) * valid } else { 0..0 }];
                let (ds_out, pm_out) = (&mut dss[q0 * valid..(q0 + W) * valid], &mut pms[q0 * valid..(q0 + W) * valid]);
                let pass = QueryPass { kv, q: q.as_flattened(), dout: dout.as_flattened(), lse: &lq, dsum: &dq_sum };
                // SAFETY: W = 8 runs only in the AVX2 kernel set (see `train_kernel_set!`).
                unsafe {
                    if mask.on {
                        query_pass_avx2::<DK, true>(&pass, bits, mask.scale, ds_out, pm_out, dq.as_flattened_mut())
                    } else {
                        query_pass_avx2::<DK, false>(&pass, bits, mask.scale, ds_out, pm_out, dq.as_flattened_mut())
                    }
                };
            }
            for (j, row) in kv.chunks_exact(2 * DK).enumerate().take(if intrinsics { 0 } else { valid }) {
                let (mut s, mut dp) = ([0f32; W], [0f32; W]);
                for f in 0..DK {
                    for l in 0..W {
                        s[l] = madd::<FMA>(q[f][l], row[f], s[l]);
                        dp[l] = madd::<FMA>(dout[f][l], row[DK + f], dp[l]);
                    }
                }
                let mf = if mask.on { mask.factors_of_bits::<FMA, W>(drop[(h * (tp / W) + q0 / W) * valid + j]) } else { [1f32; W] };
                let (mut ds, mut pm) = ([0f32; W], [0f32; W]);
                for l in 0..W {
                    let pr = exp2_neg::<FMA>(s[l] - lq[l]);
                    pm[l] = pr * mf[l];
                    ds[l] = pr * (mf[l] * dp[l] - dq_sum[l]);
                }
                // Block-major (`[query block][key][W]`): this pass writes them in sequence.
                *lanes_w_mut::<W>(dss, q0 * valid + j * W) = ds;
                *lanes_w_mut::<W>(pms, q0 * valid + j * W) = pm;
                for f in 0..DK {
                    for l in 0..W {
                        dq[f][l] = madd::<FMA>(ds[l], row[f], dq[f][l]);
                    }
                }
            }
            for (f, dqf) in dq.iter().enumerate() {
                let dst = lanes_w_mut::<W>(dqkv, (h * DK + f) * tp + q0);
                for l in 0..W {
                    dst[l] = dqf[l] * scale;
                }
            }
        }
        // dK_j = scale Σ_i dS_ij q_i and dV_j = Σ_i m_ij P_ij dO_i: dot products along the
        // queries (padded queries have dO = 0, so dS = 0 and they add nothing).
        // Two keys at a time, dK and dV in loops of their own: each query block's q (or dO) is
        // loaded once for both keys, and the accumulators fit the registers.
        let (k_rows, v_rows) = ((d + h * DK) * tp, (2 * d + h * DK) * tp);
        let k_dots = KeyDots { x: qkv, x0: h * DK * tp, tp, w: dss, keys: valid, n: tv };
        let v_dots = KeyDots { x: dctx, w: pms, ..k_dots };
        for j in (0..valid).step_by(2) {
            let j1 = if j + 1 < valid { j + 1 } else { j };
            let dk = two_key_dots::<FMA, W, DK>(&k_dots, j * W, j1 * W);
            let dv = two_key_dots::<FMA, W, DK>(&v_dots, j * W, j1 * W);
            for f in 0..DK {
                dqkv[k_rows + f * tp + j] = dk[0][f] * scale;
                dqkv[v_rows + f * tp + j] = dv[0][f];
                dqkv[k_rows + f * tp + j1] = dk[1][f] * scale;
                dqkv[v_rows + f * tp + j1] = dv[1][f];
            }
        }
    }
}

/// One query block's inputs to the backward pass over the keys: the head's keys and values
/// `[valid][2 DK]`, the block's scaled queries and dO `[DK][W]`, its log-sum-exps and D `[W]`.
#[cfg(target_arch = "x86_64")]
pub(super) struct QueryPass<'a> {
    kv: &'a [f32],
    q: &'a [f32],
    dout: &'a [f32],
    lse: &'a [f32],
    dsum: &'a [f32],
}

/// The backward pass over the keys for one block of 8 queries on AVX2, written with
/// intrinsics: dS and the dropped weights stored block-major, dQ (before the scale) into
/// `dq` `[DK][8]`. The same operations in the same order as the portable loop in
/// [`attn_bwd`], so the same bits; compiled from that loop, every key paid two bounds checks,
/// a test of the mask and four broadcasts of the keys twice, and the pass was instruction-bound.
/// `bits`: the kept weights of each key (`MASKED` only).
///
/// # Safety
/// The CPU must have AVX2 and FMA; the slice lengths are asserted.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn query_pass_avx2<const DK: usize, const MASKED: bool>(
    pass: &QueryPass,
    bits: &[u16],
    keep_scale: f32,
    dss: &mut [f32],
    pms: &mut [f32],
    dq: &mut [f32],
) {
    use std::arch::x86_64::*;
    let valid = pass.kv.len() / (2 * DK);
    assert!(
        pass.q.len() == DK * 8
            && pass.dout.len() == DK * 8
            && pass.lse.len() == 8
            && pass.dsum.len() == 8
            && dq.len() == DK * 8
            && dss.len() >= valid * 8
            && pms.len() >= valid * 8
            && (!MASKED || bits.len() >= valid)
    );
    let q: [__m256; DK] = std::array::from_fn(|f| _mm256_loadu_ps(pass.q.as_ptr().add(f * 8)));
    let dout: [__m256; DK] = std::array::from_fn(|f| _mm256_loadu_ps(pass.dout.as_ptr().add(f * 8)));
    let (lse, dsum) = (_mm256_loadu_ps(pass.lse.as_ptr()), _mm256_loadu_ps(pass.dsum.as_ptr()));
    // exp2_neg's clamp and exp2_near's rounding constant and polynomial.
    let (floor, magic) = (_mm256_set1_ps(-126.0), _mm256_set1_ps(12_582_912.0));
    let poly = crate::EXP2_POLY.map(|c| _mm256_set1_ps(c));
    let (lane_bits, keep) = (_mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128), _mm256_set1_ps(keep_scale));
    let mut acc = [_mm256_setzero_ps(); DK];
    let (kv, ds_out, pm_out) = (pass.kv.as_ptr(), dss.as_mut_ptr(), pms.as_mut_ptr());
    for j in 0..valid {
        let row = kv.add(j * 2 * DK);
        let key: [__m256; DK] = std::array::from_fn(|f| _mm256_broadcast_ss(&*row.add(f)));
        let (mut s, mut dp) = (_mm256_setzero_ps(), _mm256_setzero_ps());
        for f in 0..DK {
            s = _mm256_fmadd_ps(q[f], key[f], s);
            dp = _mm256_fmadd_ps(dout[f], _mm256_broadcast_ss(&*row.add(DK + f)), dp);
        }
        let x = _mm256_max_ps(_mm256_sub_ps(s, lse), floor);
        let y = _mm256_add_ps(x, magic);
        let r = _mm256_sub_ps(x, _mm256_sub_ps(y, magic));
        let mut p = poly[0];
        for c in &poly[1..] {
            p = _mm256_fmadd_ps(p, r, *c);
        }
        let pr = _mm256_castsi256_ps(_mm256_add_epi32(_mm256_castps_si256(p), _mm256_slli_epi32::<23>(_mm256_castps_si256(y))));
        let (pm, ds) = if MASKED {
            let kept = _mm256_cmpeq_epi32(_mm256_and_si256(_mm256_set1_epi32(*bits.get_unchecked(j) as i32), lane_bits), lane_bits);
            let mf = _mm256_and_ps(_mm256_castsi256_ps(kept), keep);
            (_mm256_mul_ps(pr, mf), _mm256_mul_ps(pr, _mm256_sub_ps(_mm256_mul_ps(mf, dp), dsum)))
        } else {
            (pr, _mm256_mul_ps(pr, _mm256_sub_ps(dp, dsum)))
        };
        _mm256_storeu_ps(ds_out.add(j * 8), ds);
        _mm256_storeu_ps(pm_out.add(j * 8), pm);
        for f in 0..DK {
            acc[f] = _mm256_fmadd_ps(ds, key[f], acc[f]);
        }
    }
    for (f, a) in acc.iter().enumerate() {
        _mm256_storeu_ps(dq.as_mut_ptr().add(f * 8), *a);
    }
}

/// The operands of the backward attention's dK / dV dot products for one head: the DK rows
/// `x_f = x[x0 + f tp ..]` and the weights `w` of `keys` keys over `n` queries (a multiple of
/// W), block-major as the pass over the keys stores them.
#[derive(Clone, Copy)]
pub(super) struct KeyDots<'a> {
    x: &'a [f32],
    x0: usize,
    tp: usize,
    w: &'a [f32],
    keys: usize,
    n: usize,
}

/// Σ_i w_a[i] x_f[i] and Σ_i w_b[i] x_f[i] for the DK rows x_f = `x[x0 + f tp ..]` over `n`
/// queries (a multiple of W), the weights block-major as the backward pass stores them: query
/// block i0 / W of key row `a` (or `b`) at `w[i0 keys + a ..][..W]`.
#[inline(always)]
pub(super) fn two_key_dots<const FMA: bool, const W: usize, const DK: usize>(rows: &KeyDots, a: usize, b: usize) -> [[f32; DK]; 2] {
    let KeyDots { x, x0, tp, w, keys, n } = *rows;
    #[cfg(target_arch = "x86_64")]
    if FMA && W == 16 {
        // SAFETY: FMA with W = 16 runs only in the AVX-512 kernel set (see `train_kernel_set!`).
        return unsafe { two_key_dots_avx512::<DK>(rows, a, b) };
    }
    #[cfg(target_arch = "x86_64")]
    if W == 8 {
        // SAFETY: W = 8 runs only in the AVX2 kernel set (see `train_kernel_set!`).
        return unsafe { two_key_dots_avx2::<DK>(rows, a, b) };
    }
    let (mut acc_a, mut acc_b) = ([[0f32; W]; DK], [[0f32; W]; DK]);
    for i0 in (0..n).step_by(W) {
        let (wa, wb) = (lanes_w::<W>(w, i0 * keys + a), lanes_w::<W>(w, i0 * keys + b));
        for f in 0..DK {
            let xf = lanes_w::<W>(x, x0 + f * tp + i0);
            for l in 0..W {
                acc_a[f][l] = madd::<FMA>(wa[l], xf[l], acc_a[f][l]);
                acc_b[f][l] = madd::<FMA>(wb[l], xf[l], acc_b[f][l]);
            }
        }
    }
    let mut out = [[0f32; DK]; 2];
    for f in 0..DK {
        out[0][f] = acc_a[f].iter().sum::<f32>();
        out[1][f] = acc_b[f].iter().sum::<f32>();
    }
    out
}

/// [`two_key_dots`] on AVX-512, written with intrinsics: the portable form compiled for
/// AVX-512 kept its accumulators on the stack and ran lane by lane (scalar multiply-adds and
/// stores), which made the AVX-512 backward pass twice as slow as the AVX2 one on one core.
///
/// # Safety
/// The CPU must have AVX-512F; the slice lengths are asserted.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn two_key_dots_avx512<const DK: usize>(rows: &KeyDots, a: usize, b: usize) -> [[f32; DK]; 2] {
    use std::arch::x86_64::*;
    let KeyDots { x, x0, tp, w, keys, n } = *rows;
    assert!(n.is_multiple_of(16) && (n == 0 || (x.len() >= x0 + (DK - 1) * tp + n && w.len() >= (n - 16) * keys + a.max(b) + 16)));
    let (mut acc_a, mut acc_b) = ([_mm512_setzero_ps(); DK], [_mm512_setzero_ps(); DK]);
    for i0 in (0..n).step_by(16) {
        let wa = _mm512_loadu_ps(w.as_ptr().add(i0 * keys + a));
        let wb = _mm512_loadu_ps(w.as_ptr().add(i0 * keys + b));
        for f in 0..DK {
            let xf = _mm512_loadu_ps(x.as_ptr().add(x0 + f * tp + i0));
            acc_a[f] = _mm512_fmadd_ps(wa, xf, acc_a[f]);
            acc_b[f] = _mm512_fmadd_ps(wb, xf, acc_b[f]);
        }
    }
    let mut out = [[0f32; DK]; 2];
    for f in 0..DK {
        out[0][f] = _mm512_reduce_add_ps(acc_a[f]);
        out[1][f] = _mm512_reduce_add_ps(acc_b[f]);
    }
    out
}

/// [`two_key_dots`] on AVX2, written with intrinsics: the portable form compiled for AVX2 kept
/// its row pointers on the stack and bounds-checked every load (three times the instructions
/// of its 8 multiply-adds), and summed each accumulator's lanes one by one. The sums of four
/// accumulators come out of one `hadd` tree.
///
/// # Safety
/// The CPU must have AVX2 and FMA; the slice lengths are asserted.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn two_key_dots_avx2<const DK: usize>(rows: &KeyDots, a: usize, b: usize) -> [[f32; DK]; 2] {
    use std::arch::x86_64::*;
    let KeyDots { x, x0, tp, w, keys, n } = *rows;
    assert!(n.is_multiple_of(8) && (n == 0 || (x.len() >= x0 + (DK - 1) * tp + n && w.len() >= (n - 8) * keys + a.max(b) + 8)));
    let (mut acc_a, mut acc_b) = ([_mm256_setzero_ps(); DK], [_mm256_setzero_ps(); DK]);
    let (xp, wp) = (x.as_ptr().add(x0), w.as_ptr());
    for i0 in (0..n).step_by(8) {
        let wa = _mm256_loadu_ps(wp.add(i0 * keys + a));
        let wb = _mm256_loadu_ps(wp.add(i0 * keys + b));
        for f in 0..DK {
            let xf = _mm256_loadu_ps(xp.add(f * tp + i0));
            acc_a[f] = _mm256_fmadd_ps(wa, xf, acc_a[f]);
            acc_b[f] = _mm256_fmadd_ps(wb, xf, acc_b[f]);
        }
    }
    [super::kernels::hsums_avx2(&acc_a), super::kernels::hsums_avx2(&acc_b)]
}
