#!/usr/bin/env python3
"""The reference PyTorch HAPTR-Light / HAPTR2-Light training step, timed as `touchstone bench
--train-batch B` times Touchstone's engines: forward + backward + AdamW on a random batch of
T x C windows with K classes, dropout on, one thread, the median of `--steps` steps after
`--warmup` warm-up steps. With `--inference`, also the forward pass as `touchstone bench` times
it: single-sample latency (median and p99 of `--calls` calls) and batch-256 throughput (best of
three), eval mode, no autograd.

The architecture is the public HAPTR / HAPTR2 reference code's (Bednarek 2023), as
`crates/touchstone-nn/src/haptr.rs` builds it: per-step projection to 16 + LayerNorm,
sinusoidal positions, a post-norm sequence-first TransformerEncoder (GELU, feed-forward 128,
dropout 0.1) with a final LayerNorm, the mean over features per step, BatchNorm over the
steps, dropout, a linear classifier; HAPTR2 adds the Modality Attention Layer (per-modality
1x1 Conv1d + BatchNorm + GELU + dropout, one-head attention across modalities) in front.
Optimiser and loss of the reference training script: AdamW (lr 1e-3, weight decay 1e-3),
class-weighted cross-entropy. The parameter counts (12,568 / 13,268 at 160 x 6, 8 classes)
are printed so they can be checked against the thesis and `touchstone bench`.

Needs torch (PyPI's build; it runs on the CPU). Usage, from the repository root:

    python3 docs/results/torch_train_bench.py --shape 160x6 --classes 8 --batch 128 \
        --json docs/results/train-engine/torch-160x6.json
"""

import argparse
import json
import math
import os
import platform
import statistics
import sys
import time

# One thread, set before torch starts its pools.
for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ[var] = "1"

import torch  # noqa: E402
from torch import nn  # noqa: E402


def positional_table(length, d_model):
    pe = torch.zeros(length, d_model)
    for pos in range(length):
        for i in range(d_model):
            k = (i // 2) * 2
            angle = pos / (10000.0 ** (k / d_model))
            pe[pos, i] = math.sin(angle) if i % 2 == 0 else math.cos(angle)
    return pe


class Haptr(nn.Module):
    def __init__(self, in_features, seq_len, n_classes, d_model=16, heads=4, layers=2, ff=128, dropout=0.1):
        super().__init__()
        self.projection = nn.Linear(in_features, d_model)
        self.projection_norm = nn.LayerNorm(d_model)
        layer = nn.TransformerEncoderLayer(d_model, heads, ff, dropout, activation="gelu", norm_first=False)
        self.encoder = nn.TransformerEncoder(layer, layers, norm=nn.LayerNorm(d_model), enable_nested_tensor=False)
        self.time_norm = nn.BatchNorm1d(seq_len)
        self.dropout = nn.Dropout(dropout)
        self.head = nn.Linear(seq_len, n_classes)
        self.register_buffer("positions", positional_table(seq_len, d_model))

    def forward(self, x):  # x: [B, T, F]
        h = self.projection_norm(self.projection(x)) + self.positions
        h = self.encoder(h.transpose(0, 1)).transpose(0, 1)  # sequence-first, as the reference
        per_step = h.mean(dim=2)  # [B, T]
        return self.head(self.dropout(self.time_norm(per_step)))


class ModalityAttention(nn.Module):
    def __init__(self, modalities, seq_len, dropout=0.1):
        super().__init__()
        self.modalities = modalities
        m = len(modalities)
        self.convs = nn.ModuleList([nn.Conv1d(len(ch), 1, 1) for ch in modalities])
        self.norms = nn.ModuleList([nn.BatchNorm1d(1) for _ in modalities])
        self.squeeze_dropout = nn.Dropout(dropout)
        self.query = nn.Linear(m, m)
        self.key = nn.Linear(seq_len, m)
        self.value = nn.Linear(seq_len, m)
        self.output = nn.Linear(m, m)
        self.dropout = nn.Dropout(dropout)

    def forward(self, x):  # x: [B, T, C]
        mods = []
        for ch, conv, norm in zip(self.modalities, self.convs, self.norms):
            xm = x[:, :, ch].transpose(1, 2)  # [B, c_m, T]
            mods.append(self.squeeze_dropout(nn.functional.gelu(norm(conv(xm)))))
        mods = torch.cat(mods, dim=1)  # [B, M, T]
        q = self.query(mods.transpose(1, 2))  # [B, T, M]
        k = self.key(mods)  # [B, M, M]
        v = self.value(mods)
        weights = torch.softmax(q @ k.transpose(1, 2) / math.sqrt(len(self.modalities)), dim=2)
        return self.output(self.dropout(weights) @ v)


class Haptr2(nn.Module):
    def __init__(self, n_channels, modalities, seq_len, n_classes):
        super().__init__()
        self.attention = ModalityAttention(modalities, seq_len)
        self.body = Haptr(n_channels + len(modalities), seq_len, n_classes)

    def forward(self, x):
        return self.body(torch.cat([x, self.attention(x)], dim=2))


def time_steps(model, t, c, k, batch, warmup, steps, seed):
    torch.manual_seed(seed)
    x = torch.randn(batch, t, c)
    y = torch.arange(batch) % k
    weights = torch.rand(k) + 0.5
    loss_fn = nn.CrossEntropyLoss(weight=weights)
    opt = torch.optim.AdamW(model.parameters(), lr=1e-3, weight_decay=1e-3)
    model.train()
    times = []
    for i in range(warmup + steps):
        start = time.perf_counter()
        opt.zero_grad(set_to_none=True)
        loss = loss_fn(model(x), y)
        loss.backward()
        opt.step()
        elapsed = time.perf_counter() - start
        if i >= warmup:
            times.append(elapsed)
    median = statistics.median(times)
    return {"median_step_s": median, "samples_per_s": batch / median, "final_loss": float(loss.detach())}


def time_inference(model, t, c, calls, seed):
    """Single-sample latency (median, p99 in µs) and batch-256 throughput, as `touchstone bench`."""
    torch.manual_seed(seed)
    model.eval()
    one = torch.randn(1, t, c)
    batch = torch.randn(256, t, c)
    with torch.inference_mode():
        for _ in range(max(calls // 10, 10)):
            model(one)
        lat = []
        for _ in range(calls):
            start = time.perf_counter()
            model(one)
            lat.append((time.perf_counter() - start) * 1e6)
        lat.sort()
        model(batch)
        best = min(_timed(lambda: model(batch)) for _ in range(3))
    return {"latency_us": {"median": statistics.median(lat), "p99": lat[min(len(lat) - 1, int(0.99 * len(lat)))]}, "throughput_per_s": 256 / best}


def _timed(f):
    start = time.perf_counter()
    f()
    return time.perf_counter() - start


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--shape", default="160x6", help="TxC of one window (C even: HAPTR2 splits it into two modalities)")
    ap.add_argument("--classes", type=int, default=8)
    ap.add_argument("--batch", type=int, default=128)
    ap.add_argument("--warmup", type=int, default=2)
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--seed", type=int, default=42)
    ap.add_argument("--models", default="haptr-light,haptr2-light")
    ap.add_argument("--inference", action="store_true", help="also time the forward pass (latency of one sample, throughput of 256)")
    ap.add_argument("--calls", type=int, default=2000, help="--inference: single-sample calls timed")
    ap.add_argument("--json", help="write the figures here as JSON")
    a = ap.parse_args()
    t, c = (int(v) for v in a.shape.lower().split("x"))
    torch.set_num_threads(1)
    torch.set_num_interop_threads(1)
    half = c // 2
    modalities = [list(range(half)), list(range(half, c))]
    results = {}
    for name in a.models.split(","):
        torch.manual_seed(a.seed)
        if name == "haptr-light":
            model = Haptr(c, t, a.classes)
        elif name == "haptr2-light":
            model = Haptr2(c, modalities, t, a.classes)
        else:
            sys.exit(f"--models: unknown model {name!r} (expected haptr-light or haptr2-light)")
        params = sum(p.numel() for p in model.parameters() if p.requires_grad)
        r = time_steps(model, t, c, a.classes, a.batch, a.warmup, a.steps, a.seed)
        r["params"] = params
        if a.inference:
            r["inference"] = time_inference(model, t, c, a.calls, a.seed)
        results[name] = r
        print(f"{name}: {params} params, {r['samples_per_s']:.1f} samples/s (median step {r['median_step_s'] * 1e3:.1f} ms, batch {a.batch})")
        if a.inference:
            i = r["inference"]
            print(f"{name}: latency median {i['latency_us']['median']:.1f} µs, p99 {i['latency_us']['p99']:.1f} µs; {i['throughput_per_s']:.0f} samples/s (batch 256)")
    out = {
        "shape": a.shape,
        "classes": a.classes,
        "batch": a.batch,
        "threads": 1,
        "torch": torch.__version__,
        "cpu_capability": torch.backends.cpu.get_cpu_capability(),
        "python": platform.python_version(),
        "models": results,
    }
    if a.json:
        tmp = a.json + ".tmp"
        with open(tmp, "w") as f:
            json.dump(out, f, indent=2)
            f.write("\n")
        os.replace(tmp, a.json)


if __name__ == "__main__":
    main()
