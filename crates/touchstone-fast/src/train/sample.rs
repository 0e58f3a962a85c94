//! One sample's training forward and backward pass through the transformer body (and HAPTR2's
//! Modality Attention Layer), on one kernel set.

use super::*;

pub(super) fn load_input(cache: &mut SampleCache, x: &[f32], d: &Dims) {
    let Dims { t, tp, c, m, .. } = *d;
    resize(&mut cache.input, (c + m) * tp);
    cache.input.iter_mut().for_each(|v| *v = 0.0);
    for step in 0..t {
        for f in 0..c {
            cache.input[f * tp + step] = x[step * c + f];
        }
    }
}

/// One sample's training forward pass.
///
/// # Safety
/// `k` must be a kernel set this CPU runs.
#[allow(unsafe_op_in_unsafe_fn)]
pub(super) unsafe fn forward_sample(k: &TrainKernels, net: &NetRef, cache: &mut SampleCache, masks: &Masks, sample: u32, work: &mut Work) {
    let Dims { t, tp, d, heads, ff, .. } = *net.dims;
    let p = net.p;
    let valid = cache.valid;
    let n_layers = net.at.layers.len();
    if let Some(mal) = &net.at.mal {
        mal_forward::<false>(mal, p, cache, masks, sample, net.dims, &mut work.mal_scratch.scores);
    }
    cache.layers.resize_with(n_layers, LayerCache::default);
    // Projection, its norm, the positions: the first layer's input.
    {
        let x = &mut cache.layers[0].x;
        resize(x, d * tp);
        (k.matmul)(&cache.input, net.proj, x, tp);
        let (g, b) = net.at.proj_norm;
        (k.ln_fwd)(x, &mut cache.xhat0, &mut cache.rstd0, &p[g..g + d], &p[b..b + d], d, tp);
        for (a, &pe) in x.iter_mut().zip(net.positions) {
            *a += pe;
        }
    }
    let scale = 1.0 / ((d / heads) as f32).sqrt();
    resize(&mut work.tmp, ff.max(3 * d) * tp);
    resize(&mut work.dff, ff * tp);
    resize(&mut cache.h, d * tp);
    for l in 0..n_layers {
        let (la, pk) = (&net.at.layers[l], &net.packs[l]);
        let site = SITE_LAYER + 4 * l as u32;
        let (head, tail) = cache.layers.split_at_mut(l + 1);
        let lc = &mut head[l];
        resize(&mut lc.qkv, 3 * d * tp);
        resize(&mut lc.ctx, d * tp);
        resize(&mut lc.lse, heads * tp);
        resize(&mut lc.x1, d * tp);
        resize(&mut lc.g, ff * tp);
        resize(&mut lc.gd, ff * tp);
        (k.matmul)(&lc.x, &pk.qkv, &mut lc.qkv, tp);
        (k.attn_fwd)(&lc.qkv, &mut lc.ctx, &mut lc.lse, &mut lc.drop, work, AttnShape { t, tp, d, heads, valid, scale }, &masks.site(site, sample));
        // x1 = LN1(x + dropout(out(ctx)))
        (k.matmul)(&lc.ctx, &pk.out, &mut work.tmp[..d * tp], tp);
        (k.mask)(&mut work.tmp[..d * tp], &masks.site(site + 1, sample));
        for ((o, &a), &b) in lc.x1.iter_mut().zip(&lc.x).zip(&work.tmp[..d * tp]) {
            *o = a + b;
        }
        (k.ln_fwd)(&mut lc.x1, &mut lc.xhat1, &mut lc.rstd1, &p[la.n1.0..la.n1.0 + d], &p[la.n1.1..la.n1.1 + d], d, tp);
        // out = LN2(x1 + dropout(ff2(dropout(gelu(ff1(x1))))))
        (k.matmul)(&lc.x1, &pk.ff1, &mut work.dff, tp);
        (k.gelu_fwd)(&work.dff, &mut lc.g, &mut lc.gd, &masks.site(site + 2, sample));
        (k.matmul)(&lc.g, &pk.ff2, &mut work.tmp[..d * tp], tp);
        (k.mask)(&mut work.tmp[..d * tp], &masks.site(site + 3, sample));
        let out = if l + 1 < n_layers { &mut tail[0].x } else { &mut cache.h };
        resize(out, d * tp);
        for ((o, &a), &b) in out.iter_mut().zip(&lc.x1).zip(&work.tmp[..d * tp]) {
            *o = a + b;
        }
        (k.ln_fwd)(out, &mut lc.xhat2, &mut lc.rstd2, &p[la.n2.0..la.n2.0 + d], &p[la.n2.1..la.n2.1 + d], d, tp);
    }
    let (g, b) = net.at.final_norm;
    (k.ln_fwd)(&mut cache.h, &mut cache.xhatf, &mut cache.rstdf, &p[g..g + d], &p[b..b + d], d, tp);
    resize(&mut cache.per_step, t);
    for step in 0..t {
        cache.per_step[step] = if step < valid { (0..d).map(|f| cache.h[f * tp + step]).sum::<f32>() / d as f32 } else { 0.0 };
    }
}

/// One sample's backward pass, from d loss / d per-step mean.
///
/// # Safety
/// `k` must be a kernel set this CPU runs.
#[allow(clippy::too_many_arguments)]
#[allow(unsafe_op_in_unsafe_fn)]
pub(super) unsafe fn backward_sample(
    k: &TrainKernels,
    net: &NetRef,
    cache: &mut SampleCache,
    dper: &[f32],
    masks: &Masks,
    sample: u32,
    work: &mut Work,
    grads: &mut [f32],
    proj_t: &Packed,
) {
    let Dims { t, tp, c, m, d, heads, ff, .. } = *net.dims;
    let p = net.p;
    let valid = cache.valid;
    let tv = valid.div_ceil(LANES) * LANES;
    let scale = 1.0 / ((d / heads) as f32).sqrt();
    resize(&mut work.dh, d * tp);
    resize(&mut work.dx1, d * tp);
    resize(&mut work.dqkv, 3 * d * tp);
    resize(&mut work.dctx, d * tp);
    resize(&mut work.tmp, ff.max(3 * d) * tp);
    resize(&mut work.dff, ff * tp);
    let dh = &mut work.dh;
    dh.iter_mut().for_each(|v| *v = 0.0);
    for step in 0..valid.min(t) {
        for f in 0..d {
            dh[f * tp + step] = dper[step] / d as f32;
        }
    }
    {
        let (g, b) = net.at.final_norm;
        let (dg, db) = two_mut(grads, g, b, d);
        (k.ln_bwd)(dh, &cache.xhatf, &cache.rstdf, &p[g..g + d], dg, db, d, tp, tv);
    }
    for l in (0..net.at.layers.len()).rev() {
        let (la, pk, lc) = (&net.at.layers[l], &net.packs[l], &cache.layers[l]);
        let site = SITE_LAYER + 4 * l as u32;
        // LN2: dh → d(x1 + r2).
        {
            let (dg, db) = two_mut(grads, la.n2.0, la.n2.1, d);
            (k.ln_bwd)(&mut work.dh, &lc.xhat2, &lc.rstd2, &p[la.n2.0..la.n2.0 + d], dg, db, d, tp, tv);
        }
        work.dx1.copy_from_slice(&work.dh);
        let df = &mut work.tmp[..d * tp];
        df.copy_from_slice(&work.dh);
        (k.mask)(df, &masks.site(site + 3, sample));
        // ff2: the weight gradient from the kept dropped-out activations.
        {
            let (gw, gb) = two_mut(grads, la.ff2.0, la.ff2.1, ff * d);
            (k.outer)(&lc.g, &work.tmp[..d * tp], ff, d, tp, tv, gw, &mut gb[..d]);
        }
        // d gelu input = (W2ᵀ df) · mask · gelu'(u), the last factor kept by the forward pass.
        (k.matmul)(&work.tmp[..d * tp], &pk.ff2_t, &mut work.dff, tp);
        (k.gelu_bwd)(&lc.gd, &mut work.dff);
        {
            let (gw, gb) = two_mut(grads, la.ff1.0, la.ff1.1, d * ff);
            (k.outer)(&lc.x1, &work.dff, d, ff, tp, tv, gw, &mut gb[..ff]);
        }
        (k.matmul)(&work.dff, &pk.ff1_t, &mut work.tmp[..d * tp], tp);
        for (a, &b) in work.dx1.iter_mut().zip(&work.tmp[..d * tp]) {
            *a += b;
        }
        // LN1: dx1 → d(x + r1).
        {
            let (dg, db) = two_mut(grads, la.n1.0, la.n1.1, d);
            (k.ln_bwd)(&mut work.dx1, &lc.xhat1, &lc.rstd1, &p[la.n1.0..la.n1.0 + d], dg, db, d, tp, tv);
        }
        work.dh.copy_from_slice(&work.dx1);
        let dmha = &mut work.tmp[..d * tp];
        dmha.copy_from_slice(&work.dx1);
        (k.mask)(dmha, &masks.site(site + 1, sample));
        {
            let (gw, gb) = two_mut(grads, la.o.0, la.o.1, d * d);
            (k.outer)(&lc.ctx, &work.tmp[..d * tp], d, d, tp, tv, gw, &mut gb[..d]);
        }
        (k.matmul)(&work.tmp[..d * tp], &pk.out_t, &mut work.dctx, tp);
        (k.attn_bwd)(
            &lc.qkv,
            &lc.ctx,
            &work.dctx,
            &lc.lse,
            &lc.drop,
            &mut work.dqkv,
            &mut work.kv,
            AttnShape { t, tp, d, heads, valid, scale },
            &masks.site(site, sample),
        );
        for (j, (w, b)) in [la.q, la.k, la.v].into_iter().enumerate() {
            let (gw, gb) = two_mut(grads, w, b, d * d);
            (k.outer)(&lc.x, &work.dqkv[j * d * tp..(j + 1) * d * tp], d, d, tp, tv, gw, &mut gb[..d]);
        }
        (k.matmul)(&work.dqkv, &pk.qkv_t, &mut work.tmp[..d * tp], tp);
        for (a, &b) in work.dh.iter_mut().zip(&work.tmp[..d * tp]) {
            *a += b;
        }
    }
    // The projection's norm and the projection.
    {
        let (g, b) = net.at.proj_norm;
        let (dg, db) = two_mut(grads, g, b, d);
        (k.ln_bwd)(&mut work.dh, &cache.xhat0, &cache.rstd0, &p[g..g + d], dg, db, d, tp, tv);
    }
    let f_in = c + m;
    {
        let (pw, pb) = net.at.proj;
        let (gw, gb) = two_mut(grads, pw, pb, f_in * d);
        (k.outer)(&cache.input, &work.dh, f_in, d, tp, tv, gw, &mut gb[..d]);
    }
    if let Some(mal) = &net.at.mal {
        resize(&mut work.din, f_in * tp);
        (k.matmul)(&work.dh, proj_t, &mut work.din, tp);
        mal_backward(mal, p, cache, masks, sample, work, grads, net.dims);
    }
}
