"""Issue 35: which novelty score, chosen by measurement over five seeds. For every seed and every
left-out terrain of the wheeled-robot set: HAPTR2-Light (spectrogram front-end) trained on the
other three, exactly as docs/results/adapt-seeds trains its base models; then candidate scores of
the unseen terrain's windows against held-out known windows (AUROC), each computed in numpy on
the model folder's own exemplar memory (read from `exemplars.safetensors`), beside the energy of
the logits and Touchstone's own score. The numpy row of the chosen score must equal Touchstone's
(checked: the largest difference is printed and stored).

Candidates: the plain distance to the k-th nearest memory window or the local outlier factor
(Breunig et al. 2000, scikit-learn's), on the spectral signature with one or several Welch
segment lengths, with every entry standardised over the memory and optionally weighted by how
well it separates the memory's classes (the square root of its Fisher ratio).

    docs/results/regenerate.sh novelty-scores
    (= RAYON_NUM_THREADS=1 python docs/results/novelty_scores.py ../shared/data/vulpi_terrain docs/results/novelty-scores)
"""
import json
import os
import struct
import sys
import tempfile

import numpy as np
from sklearn.metrics import roc_auc_score
from sklearn.neighbors import LocalOutlierFactor

import adapt_loco as study  # the splits and the recipe, exactly as the adaptation studies read them
from novelty_loco import cpu

SEEDS = (0, 1, 2, 3, 4)
CHOSEN = "fisher-lof10 (8+16+32)"
FLOOR = 1e-12
MIN_WITHIN_VARIANCE = 0.01  # as touchstone-models' novelty.rs
SCORED_PER_CLASS = 128  # as novelty.rs: the memory windows of one class the score reads
STREAM_WINDOWS = (5, 10, 20)  # a stream's trailing mean: 0.4, 0.9 and 1.9 s more of driving


def read_memory(folder):
    """The exemplar memory of a model folder: raw windows `(n, channels, steps)` and labels."""
    raw = open(os.path.join(folder, "exemplars.safetensors"), "rb").read()
    (n,) = struct.unpack("<Q", raw[:8])
    header = json.loads(raw[8:8 + n])
    body = raw[8 + n:]
    arr = {k: np.frombuffer(body[v["data_offsets"][0]:v["data_offsets"][1]], dtype={"F32": "<f4", "U32": "<u4"}[v["dtype"]])
           for k, v in header.items() if k != "__metadata__"}
    c, lengths = int(arr["channels"][0]), arr["lengths"].astype(int)
    assert len(set(lengths)) == 1, "windows of one length"
    windows = arr["signals"].reshape(len(lengths), lengths[0], c).transpose(0, 2, 1)
    labels = arr["labels"].astype(int)
    # The score's windows: the first SCORED_PER_CLASS of each class in the file's order (novelty.rs).
    keep = np.concatenate([np.flatnonzero(labels == k)[:SCORED_PER_CLASS] for k in np.unique(labels)])
    keep.sort()
    return windows[keep], labels[keep]


def signature(X, segments):
    """Per channel: the Welch log-power spectrum at each segment length (Hann, half overlap, each
    segment's mean removed), then the mean and the log standard deviation (touchstone-data's
    signature.rs, in float64)."""
    n, c, t = X.shape
    parts = []
    for seg in segments:
        hann = np.hanning(seg)
        starts = range(0, t - seg + 1, seg // 2)
        power = sum(np.abs(np.fft.rfft((X[:, :, s:s + seg] - X[:, :, s:s + seg].mean(-1, keepdims=True)) * hann, axis=-1)) ** 2 for s in starts)
        parts.append(np.log(power / len(starts) + FLOOR))
    std = X.std(-1)
    parts += [X.mean(-1)[..., None], np.log(np.where(std > 0, std, 1.0))[..., None]]
    return np.concatenate(parts, -1).reshape(n, -1)


def fisher_weights(Z, y):
    classes = np.unique(y)
    means = {k: Z[y == k].mean(0) for k in classes}
    between = sum((y == k).sum() * (means[k] - Z.mean(0)) ** 2 for k in classes) / len(y)
    within = sum(((Z[y == k] - means[k]) ** 2).sum(0) for k in classes) / len(y)
    return np.sqrt(between / np.maximum(within, MIN_WITHIN_VARIANCE))


def candidates(memory, labels, queries):
    """name -> score of each query window (higher: less like the memory)."""
    out = {}
    for segs in ((32,), (16, 32), (8, 16, 32)):
        R, Q = signature(memory, segs), signature(queries, segs)
        mu, sd = R.mean(0), R.std(0)
        sd = np.where(sd > 0, sd, 1.0)
        Rz, Qz = (R - mu) / sd, (Q - mu) / sd
        w = fisher_weights(Rz, labels)
        name = "+".join(map(str, segs))
        lof = lambda A, B, k: -LocalOutlierFactor(n_neighbors=k, novelty=True).fit(A).score_samples(B)
        knn = lambda A, B, k: np.sqrt(np.sort(((B[:, None, :] - A[None]) ** 2).sum(-1), 1)[:, k - 1])
        if segs == (32,):
            out[f"knn3 ({name})"] = knn(Rz, Qz, 3)
            out[f"lof10 ({name})"] = lof(Rz, Qz, 10)
            out[f"fisher-knn3 ({name})"] = knn(Rz * w, Qz * w, 3)
        out[f"fisher-lof10 ({name})"] = lof(Rz * w, Qz * w, 10)
        if segs == (8, 16, 32):
            for k in (5, 20):
                out[f"fisher-lof{k} ({name})"] = lof(Rz * w, Qz * w, k)
            out[f"fisher²-lof10 ({name})"] = lof(Rz * w ** 2, Qz * w ** 2, 10)
    return out


def main(root, out):
    terrains = sorted(c for c in os.listdir(root) if os.path.isdir(os.path.join(root, c)))
    rows, worst = [], 0.0
    for seed in SEEDS:
        study.SEED = seed
        for left in terrains:
            known, unseen, test, _first, _adapt = study.split(root, terrains, left)
            base = study.classifier()
            base.fit(known.X[~test], known.y[~test], groups=known.groups[~test])
            queries = np.concatenate([known.X[test], unseen.X])
            is_new = np.r_[np.zeros(test.sum(), bool), np.ones(len(unseen.X), bool)]
            with tempfile.TemporaryDirectory() as d:
                base.save(d)
                memory, labels = read_memory(d)
            energy, touchstone_score = base.model_.novelty_parts(queries)
            scores = {"energy": energy, "touchstone score": base.novelty_score(queries), **candidates(memory, labels, queries)}
            # Standardised on the held-out known windows: the most a sum of the two could give.
            z = lambda v: (v - v[~is_new].mean()) / v[~is_new].std()
            scores["fisher-lof10 (8+16+32) + energy, each standardised"] = z(scores[CHOSEN]) + z(energy)
            groups = np.concatenate([known.groups[test], unseen.groups])
            for n in STREAM_WINDOWS:
                scores[f"touchstone score, log averaged over the last {n} windows"] = study.trailing_mean(np.log(touchstone_score), groups, n)
            worst = max(worst, float(np.max(np.abs(scores[CHOSEN] - touchstone_score) / np.maximum(1.0, np.abs(touchstone_score)))))
            row = {"seed": seed, "class": left, "memory_windows": int(len(labels)), **{k: float(roc_auc_score(is_new, v)) for k, v in scores.items()}}
            print(json.dumps(row), flush=True)
            rows.append(row)
    names = [k for k in rows[0] if k not in ("seed", "class", "memory_windows")]
    per_seed = {k: [float(np.mean([r[k] for r in rows if r["seed"] == s])) for s in SEEDS] for k in names}
    per_class = {k: {c: float(np.mean([r[k] for r in rows if r["class"] == c])) for c in terrains} for k in names}
    summary = {k: {"mean": float(np.mean(per_seed[k])), "sd": float(np.std(per_seed[k], ddof=1)), "per_seed": per_seed[k], "per_class": per_class[k]}
               for k in names}
    report = {"rows": rows, "scores": summary, "chosen": CHOSEN, "numpy_vs_touchstone_max_rel_diff": worst, "seeds": list(SEEDS),
              "model": "haptr2-light", "features": "spectrogram", "cpu": cpu(), "command": "docs/results/regenerate.sh novelty-scores"}
    os.makedirs(out, exist_ok=True)
    with open(os.path.join(out, "report.json"), "w") as f:
        json.dump(report, f, indent=2)
    md = [
        "# Which novelty score: candidates over five seeds",
        "",
        "Issue 35's novelty score, chosen by measurement: AUROC of each candidate at telling the",
        "left-out terrain's windows from held-out windows of the three known ones, HAPTR2-Light +",
        "spectrogram trained on the known terrains (the base models of",
        "[adapt-seeds](../adapt-seeds/README.md), seeds " + ", ".join(map(str, SEEDS)) + "). Every memory candidate is",
        "computed on the model folder's own exemplar memory (" + f"{rows[0]['memory_windows']}" + " windows), entries standardised",
        "over it; `fisher` weights each entry by the square root of its Fisher ratio over the memory's",
        "classes; `lofK` is the local outlier factor with K neighbours, `knnK` the distance to the",
        "K-th nearest memory window; (8+16+32) the Welch segment lengths of the signature.",
        f"Command: `docs/results/regenerate.sh novelty-scores` ({cpu()}).",
        "",
        "| score | mean ± sd over seeds | " + " | ".join(terrains) + " |",
        "|---|---|" + "---|" * len(terrains),
        *[f"| {'**' + k + '**' if k == CHOSEN else k} | {summary[k]['mean']:.3f} ± {summary[k]['sd']:.3f} | "
          + " | ".join(f"{per_class[k][c]:.3f}" for c in terrains) + " |" for k in names],
        "",
        f"`touchstone score` is what `predict` gives (`novelty`); it equals the numpy `{CHOSEN}` row to",
        f"a relative {worst:.1e} at most. The issue's floor is 0.90 on average.",
        "",
        "The `log averaged over the last N windows` rows are not per-window scores: each window's",
        "log factor is averaged with those of the N − 1 windows before it in its 5 s partition",
        "(recording order, 0.1 s apart), as a stream that smooths the score would see it after",
        "(N − 1) × 0.1 s more of the same ground: what `predict --stream`, the bag replay, `ros2 node`",
        "and Python's `Stream` give at the training stride (`--novelty-window N`, 10 by default;",
        "the CLI's novelty test checks the stream against this mean), judged against the per-window threshold.",
        "",
    ]
    with open(os.path.join(out, "README.md"), "w") as f:
        f.write("\n".join(md))


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
