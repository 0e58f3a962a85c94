//! HAPTR2's Modality Attention Layer in training: the per-modality squeeze, its BatchNorm over
//! the batch, and the forward and backward of the attention over modalities.

use super::*;

/// HAPTR2's squeeze convolutions of one sample: `z` `[M][Tp]` (zero past T).
pub(super) fn mal_squeeze(mal: &MalAt, p: &[f32], cache: &mut SampleCache, d: &Dims) {
    let Dims { t, tp, .. } = *d;
    let mm = mal.squeeze.len();
    resize(&mut cache.mal.z, mm * tp);
    for (k, sq) in mal.squeeze.iter().enumerate() {
        for step in 0..tp {
            cache.mal.z[k * tp + step] = if step < t {
                sq.channels.iter().enumerate().fold(p[sq.b], |a, (j, &ch)| a + p[sq.w + j] * cache.input[ch * tp + step])
            } else {
                0.0
            };
        }
    }
}

/// BatchNorm of each squeezed modality over the batch and all T steps (training statistics;
/// running ones updated): `zhat` per sample, each modality's 1/σ in `rstd`.
pub(super) fn mal_batch_norm(mal: &MalAt, p: &mut [f32], caches: &mut [SampleCache], rstd: &mut Vec<f32>, d: &Dims) {
    let Dims { t, tp, m, .. } = *d;
    let n = (caches.len() * t) as f32;
    rstd.clear();
    for c in caches.iter_mut() {
        resize(&mut c.mal.zhat, m * tp);
    }
    for (k, sq) in mal.squeeze.iter().enumerate() {
        let mean = caches.iter().map(|c| c.mal.z[k * tp..k * tp + t].iter().sum::<f32>()).sum::<f32>() / n;
        let var = caches.iter().map(|c| c.mal.z[k * tp..k * tp + t].iter().map(|z| (z - mean).powi(2)).sum::<f32>()).sum::<f32>() / n;
        let r = 1.0 / (var + BN_EPS).sqrt();
        let [_, _, rm, rv] = sq.bn;
        p[rm] = p[rm] * (1.0 - BN_MOMENTUM) + mean * BN_MOMENTUM;
        p[rv] = p[rv] * (1.0 - BN_MOMENTUM) + var * BN_MOMENTUM;
        for c in caches.iter_mut() {
            for step in 0..tp {
                c.mal.zhat[k * tp + step] = if step < t { (c.mal.z[k * tp + step] - mean) * r } else { 0.0 };
            }
        }
        rstd.push(r);
    }
}

/// The per-modality BatchNorm's backward (from the gradient w.r.t. its output, in
/// `work.mal[s]`), then the squeeze convolutions' weight gradients.
pub(super) fn mal_batch_norm_backward(mal: &MalAt, p: &[f32], caches: &[SampleCache], rstd: &[f32], work: &Work, grads: &mut [f32], d: &Dims) {
    let Dims { t, tp, .. } = *d;
    let n = (caches.len() * t) as f32;
    for (k, sq) in mal.squeeze.iter().enumerate() {
        let [g, beta, _, _] = sq.bn;
        let (mut sum_dy, mut sum_dyx) = (0f32, 0f32);
        for (s, c) in caches.iter().enumerate() {
            for step in 0..t {
                let dy = work.mal[s][k * tp + step];
                sum_dy += dy;
                sum_dyx += dy * c.mal.zhat[k * tp + step];
            }
        }
        grads[g] += sum_dyx;
        grads[beta] += sum_dy;
        let (m1, m2) = (sum_dy * p[g] / n, sum_dyx * p[g] / n);
        for (s, c) in caches.iter().enumerate() {
            for step in 0..t {
                let dz = rstd[k] * (work.mal[s][k * tp + step] * p[g] - m1 - c.mal.zhat[k * tp + step] * m2);
                grads[sq.b] += dz;
                for (j, &ch) in sq.channels.iter().enumerate() {
                    grads[sq.w + j] += dz * c.input[ch * tp + step];
                }
            }
        }
    }
}

/// HAPTR2's Modality Attention Layer after the squeeze BatchNorm, for one sample: GELU and
/// dropout of each modality, queries per step, keys and values per modality over all T steps,
/// softmax over the modalities, the attended rows into `input[C..C + M]`.
#[allow(clippy::too_many_arguments)]
pub(super) fn mal_forward<const FMA: bool>(
    mal: &MalAt,
    p: &[f32],
    cache: &mut SampleCache,
    masks: &Masks,
    sample: u32,
    dims: &Dims,
    scores: &mut Vec<f32>,
) {
    let Dims { t, tp, c, m, .. } = *dims;
    let mc = &mut cache.mal;
    for buf in [&mut mc.sq, &mut mc.query, &mut mc.w, &mut mc.wd, &mut mc.att] {
        resize(buf, m * tp);
        buf.iter_mut().for_each(|v| *v = 0.0);
    }
    resize(&mut mc.key, m * m);
    resize(&mut mc.value, m * m);
    for (k, sq) in mal.squeeze.iter().enumerate() {
        let [g, b, _, _] = sq.bn;
        let mask = masks.site(SITE_SQUEEZE + k as u32, sample);
        for step in 0..t {
            let y = gelu::<FMA>(mc.zhat[k * tp + step] * p[g] + p[b]);
            mc.sq[k * tp + step] = if mask.on { y * mask.factor(step as u32) } else { y };
        }
    }
    let (qw, qb) = mal.q;
    for j in 0..m {
        for step in 0..t {
            mc.query[j * tp + step] = (0..m).fold(p[qb + j], |a, i| a + p[qw + i * m + j] * mc.sq[i * tp + step]);
        }
    }
    for (lin, out) in [(mal.k, &mut mc.key), (mal.v, &mut mc.value)] {
        for k in 0..m {
            for o in 0..m {
                out[k * m + o] = (0..t).fold(p[lin.1 + o], |a, step| a + p[lin.0 + step * m + o] * mc.sq[k * tp + step]);
            }
        }
    }
    let inv = 1.0 / (m as f32).sqrt();
    let mask = masks.site(SITE_MAL_WEIGHTS, sample);
    let s = zeroed(scores, m);
    for step in 0..t {
        for (k, sk) in s.iter_mut().enumerate() {
            *sk = (0..m).map(|j| mc.query[j * tp + step] * mc.key[k * m + j]).sum::<f32>() * inv;
        }
        let max = s.iter().fold(f32::NEG_INFINITY, |a, &v| a.max(v));
        let sum: f32 = s.iter().map(|v| (v - max).exp()).sum();
        for k in 0..m {
            let w = (s[k] - max).exp() / sum;
            mc.w[k * tp + step] = w;
            mc.wd[k * tp + step] = if mask.on { w * mask.factor((k * tp + step) as u32) } else { w };
        }
        for o in 0..m {
            mc.att[o * tp + step] = (0..m).map(|k| mc.wd[k * tp + step] * mc.value[k * m + o]).sum();
        }
    }
    let (ow, ob) = mal.o;
    for o in 0..m {
        for step in 0..tp {
            cache.input[(c + o) * tp + step] =
                if step < t { (0..m).fold(p[ob + o], |a, i| a + p[ow + i * m + o] * mc.att[i * tp + step]) } else { 0.0 };
        }
    }
}

/// The MAL's backward for one sample, from the gradient of its rows of the body's input
/// (`work.din[C..C + M]`) to the gradient of the squeeze BatchNorm's output (`work.mal[sample]`).
#[allow(clippy::too_many_arguments)]
pub(super) fn mal_backward(mal: &MalAt, p: &[f32], cache: &SampleCache, masks: &Masks, sample: u32, work: &mut Work, grads: &mut [f32], dims: &Dims) {
    let Dims { t, tp, c, m, .. } = *dims;
    let mc = &cache.mal;
    let dout = &work.din[c * tp..(c + m) * tp];
    let (ow, ob) = mal.o;
    let mut sc = std::mem::take(&mut work.mal_scratch);
    let datt = zeroed(&mut sc.datt, m * tp);
    for o2 in 0..m {
        for step in 0..t {
            let g = dout[o2 * tp + step];
            grads[ob + o2] += g;
            for o in 0..m {
                grads[ow + o * m + o2] += mc.att[o * tp + step] * g;
                datt[o * tp + step] += p[ow + o * m + o2] * g;
            }
        }
    }
    let dvalue = zeroed(&mut sc.dvalue, m * m);
    let dw = zeroed(&mut sc.dw, m * tp);
    let mask = masks.site(SITE_MAL_WEIGHTS, sample);
    for step in 0..t {
        for k in 0..m {
            let mut g = 0f32;
            for o in 0..m {
                g += datt[o * tp + step] * mc.value[k * m + o];
                dvalue[k * m + o] += mc.wd[k * tp + step] * datt[o * tp + step];
            }
            dw[k * tp + step] = if mask.on { g * mask.factor((k * tp + step) as u32) } else { g };
        }
    }
    let inv = 1.0 / (m as f32).sqrt();
    let dquery = zeroed(&mut sc.dquery, m * tp);
    let dkey = zeroed(&mut sc.dkey, m * m);
    for step in 0..t {
        let dot: f32 = (0..m).map(|k| mc.w[k * tp + step] * dw[k * tp + step]).sum::<f32>() * mutation::keep(Term::ModalitySoftmax);
        for k in 0..m {
            let ds = mc.w[k * tp + step] * (dw[k * tp + step] - dot) * inv;
            for j in 0..m {
                dquery[j * tp + step] += ds * mc.key[k * m + j];
                dkey[k * m + j] += ds * mc.query[j * tp + step];
            }
        }
    }
    let dsq = zeroed(&mut sc.dsq, m * tp);
    let (qw, qb) = mal.q;
    for j in 0..m {
        for step in 0..t {
            let g = dquery[j * tp + step];
            grads[qb + j] += g;
            for i in 0..m {
                grads[qw + i * m + j] += mc.sq[i * tp + step] * g;
                dsq[i * tp + step] += p[qw + i * m + j] * g;
            }
        }
    }
    for (lin, dlin) in [(mal.k, &*dkey), (mal.v, &*dvalue)] {
        for k in 0..m {
            for o in 0..m {
                let g = dlin[k * m + o];
                grads[lin.1 + o] += g;
                for step in 0..t {
                    grads[lin.0 + step * m + o] += mc.sq[k * tp + step] * g;
                    dsq[k * tp + step] += p[lin.0 + step * m + o] * g;
                }
            }
        }
    }
    if work.mal.len() <= sample as usize {
        work.mal.resize_with(sample as usize + 1, Vec::new);
    }
    let out = &mut work.mal[sample as usize];
    resize(out, m * tp);
    out.iter_mut().for_each(|v| *v = 0.0);
    for (k, sq) in mal.squeeze.iter().enumerate() {
        let [g, b, _, _] = sq.bn;
        let mask = masks.site(SITE_SQUEEZE + k as u32, sample);
        for step in 0..t {
            let y = mc.zhat[k * tp + step] * p[g] + p[b];
            let mf = if mask.on { mask.factor(step as u32) } else { 1.0 };
            out[k * tp + step] = dsq[k * tp + step] * mf * gelu_grad::<false>(y);
        }
    }
    work.mal_scratch = sc;
}
