"""Adapt on the robot (issue 35): for each terrain of the wheeled-robot set in turn, HAPTR2-Light
with the spectrogram front-end (the best recipe) is trained on the other three; then it learns
the left-out terrain from a minute of its driving with `partial_fit` (the library call behind
`touchstone adapt`: the head grows, the exemplar memory is replayed) and is tested on the
terrain's remaining partitions and on held-out partitions of the known ones.

Splits are by 5 s partition, as the CV groups: 20 % of each known terrain's partitions are held
out (seeded); the new terrain adapts on at most 12 of its partitions (a minute of driving) and at
most half of them, drawn as the CV draws its groups (seeded), and is tested on the rest, so no
partition is both adapted on and tested. A harder variant beside it (`first_minute`): the first
partitions in recording order, as a robot that has just driven onto the terrain would have. Beside it, the baseline: retraining from scratch on the
known training partitions plus the adaptation partitions. The curve adapts on the first 10, 20,
50, 100 and all adaptation windows. Last, the exemplar memory's size (`exemplars` 64 to 512
windows per class) against what adaptation keeps and the base's novelty score.

    docs/results/regenerate.sh adapt
    (= RAYON_NUM_THREADS=1 python docs/results/adapt_loco.py ../shared/data/vulpi_terrain docs/results/adapt)
"""
import copy
import json
import os
import re
import sys
import time

import numpy as np
from sklearn.metrics import roc_auc_score

from touchstone import _native

import touchstone as ts
from novelty_loco import cpu, vulpi  # the terrain subsets and the CPU line, as that study reads them

SEED = 0
PARTITION_S = 5.0
MAX_ADAPT_S = 60.0
CURVE = (10, 20, 50, 100, None)
MEMORY_SIZES = (64, 128, 256, 512)
DEFAULT_MEMORY = 256  # touchstone-models' adapt::DEFAULT_PER_CLASS
SCORED_PER_CLASS = 128  # touchstone-models' novelty::SCORED_PER_CLASS
STREAM_SPAN = 10  # touchstone-models' novelty::DEFAULT_STREAM_SPAN


def natural(s):
    """`run2/part10` after `run2/part9`: digits compare as numbers (recording order)."""
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", str(s))]


def classifier():
    return ts.HaptrClassifier(variant="haptr2", modalities=MODALITIES, features="spectrogram", random_state=SEED)


def accuracy(clf, X, y):
    return float(np.mean(clf.predict(X) == y)) if len(y) else float("nan")


def split(root, terrains, left):
    """The known terrains, the left-out one, the known test mask (20 % of each terrain's
    partitions), and the left-out terrain's first-minute and adaptation masks."""
    global MODALITIES
    known = vulpi(root, [c for c in terrains if c != left])
    unseen = vulpi(root, [left])
    MODALITIES = ",".join(f"{m}:{c[0]}-{c[-1]}" for m, c in known.modalities)
    rng = np.random.default_rng(SEED)
    test = np.zeros(len(known), dtype=bool)
    for c in known.class_names:
        parts = np.unique(known.groups[known.y == c])
        held = rng.choice(parts, size=max(1, round(0.2 * len(parts))), replace=False)
        test |= (known.y == c) & np.isin(known.groups, held)
    parts = sorted(np.unique(unseen.groups), key=natural)
    n_adapt = min(int(MAX_ADAPT_S // PARTITION_S), len(parts) // 2)
    first = np.isin(unseen.groups, parts[:n_adapt])
    adapt_mask = np.isin(unseen.groups, np.random.default_rng(SEED).choice(parts, size=n_adapt, replace=False))
    return known, unseen, test, first, adapt_mask


def trailing_mean(score, groups, n):
    """Each window's mean of `score` over the last `n` windows of its recording (partition), itself
    included: what a stream that averages the score would give, windows in recording order
    (consecutive windows are 0.1 s apart)."""
    out = np.empty_like(score)
    for g in np.unique(groups):
        at = np.flatnonzero(groups == g)
        sums = np.cumsum(np.r_[0.0, score[at]])
        for j, i in enumerate(at):
            lo = max(0, j - n + 1)
            out[i] = (sums[j + 1] - sums[lo]) / (j + 1 - lo)
    return out


def memory_sweep(root, terrains, sizes):
    """The exemplar memory's size (`exemplars`, windows per class) against what adaptation keeps
    and the novelty score: each left-out terrain, default adaptation options."""
    out = []
    for size in sizes:
        per = []
        for left in terrains:
            known, unseen, test, _, adapt_mask = split(root, terrains, left)
            Xk, yk = known.X[test], known.y[test]
            base = ts.HaptrClassifier(variant="haptr2", modalities=MODALITIES, features="spectrogram", random_state=SEED, exemplars=size)
            base.fit(known.X[~test], known.y[~test], groups=known.groups[~test])
            score = np.concatenate([base.novelty_score(Xk), base.novelty_score(unseen.X)])
            is_new = np.concatenate([np.zeros(len(Xk), bool), np.ones(len(unseen.X), bool)])
            before = accuracy(base, Xk, yk)
            adapted = copy.deepcopy(base).partial_fit(unseen.X[adapt_mask], unseen.y[adapt_mask], groups=unseen.groups[adapt_mask])
            per.append({
                "class": left,
                "new_class_accuracy": accuracy(adapted, unseen.X[~adapt_mask], unseen.y[~adapt_mask]),
                "old_accuracy_drop": before - accuracy(adapted, Xk, yk),
                "novelty_auroc": float(roc_auc_score(is_new, score)),
                "adapt_s": adapted.model_.manifest()["adaptations"][-1]["adapt_s"],
                "memory_bytes": base.model_.manifest()["exemplars"]["bytes"],
            })
        row = {"per_class": size, **{k: float(np.mean([r[k] for r in per])) for k in per[0] if k != "class"}, "rows": per}
        print(json.dumps({k: v for k, v in row.items() if k != "rows"}), flush=True)
        out.append(row)
    return out


def main(root, out):
    terrains = sorted(c for c in os.listdir(root) if os.path.isdir(os.path.join(root, c)))
    rows, curves, firsts = [], {}, []
    for left in terrains:
        known, unseen, test, first, adapt_mask = split(root, terrains, left)
        n_adapt = len(np.unique(unseen.groups[adapt_mask]))
        Xa, ya, ga = unseen.X[adapt_mask], unseen.y[adapt_mask], unseen.groups[adapt_mask]
        Xn, yn = unseen.X[~adapt_mask], unseen.y[~adapt_mask]
        Xk, yk = known.X[test], known.y[test]

        base = classifier()
        start = time.perf_counter()
        base.fit(known.X[~test], known.y[~test], groups=known.groups[~test])
        base_s = time.perf_counter() - start
        energy = np.concatenate([base.novelty_score(Xk), base.novelty_score(unseen.X)])
        is_new = np.concatenate([np.zeros(len(Xk), bool), np.ones(len(unseen.X), bool)])
        old_before = accuracy(base, Xk, yk)

        adapted = copy.deepcopy(base)
        start = time.perf_counter()
        adapted.partial_fit(Xa, ya, groups=ga)
        adapt_wall = time.perf_counter() - start
        record = adapted.model_.manifest()["adaptations"][-1]

        # The first minute in recording order instead.
        m = copy.deepcopy(base).partial_fit(unseen.X[first], unseen.y[first], groups=unseen.groups[first])
        first_minute = {
            "class": left,
            "adapt_windows": int(first.sum()),
            "new_class_accuracy": accuracy(m, unseen.X[~first], unseen.y[~first]),
            "old_accuracy_after": accuracy(m, Xk, yk),
            "adapt_s": round(m.model_.manifest()["adaptations"][-1]["adapt_s"], 2),
        }
        print(json.dumps(first_minute), flush=True)
        firsts.append(first_minute)

        curve = []
        for n in CURVE:
            if n is not None and n >= len(ya):
                continue
            pick = np.sort(np.random.default_rng(SEED).choice(len(ya), size=n, replace=False)) if n else np.arange(len(ya))
            m = copy.deepcopy(base).partial_fit(Xa[pick], ya[pick], groups=ga[pick])
            curve.append({"adapt_windows": int(len(pick)), "new_class_accuracy": accuracy(m, Xn, yn), "old_accuracy": accuracy(m, Xk, yk)})
        curves[left] = curve

        scratch = classifier()
        start = time.perf_counter()
        scratch.fit(np.concatenate([known.X[~test], Xa]), np.concatenate([known.y[~test], ya]), groups=np.concatenate([known.groups[~test], ga]))
        scratch_s = time.perf_counter() - start

        row = {
            "class": left,
            "adapt_windows": int(len(ya)),
            "adapt_partitions": int(n_adapt),
            "adapt_driving_s": n_adapt * PARTITION_S,
            "adapt_s": round(record["adapt_s"], 2),
            "adapt_wall_s": round(adapt_wall, 2),
            "adapt_epochs": record["epochs"],
            "replayed_windows": record["replayed_windows"],
            "new_test_windows": int(len(yn)),
            "old_test_windows": int(len(yk)),
            "new_class_accuracy": accuracy(adapted, Xn, yn),
            "old_accuracy_before": old_before,
            "old_accuracy_after": accuracy(adapted, Xk, yk),
            "novelty_auroc": float(roc_auc_score(is_new, energy)),
            # As a stream gives it: the log factor averaged over the last windows of the partition.
            "novelty_auroc_stream": float(roc_auc_score(is_new, trailing_mean(np.log(energy), np.concatenate([known.groups[test], unseen.groups]), STREAM_SPAN))),
            "base_train_s": round(base_s, 1),
            "retrain_new_class_accuracy": accuracy(scratch, Xn, yn),
            "retrain_old_accuracy": accuracy(scratch, Xk, yk),
            "retrain_s": round(scratch_s, 1),
        }
        print(json.dumps(row), flush=True)
        rows.append(row)

    keys = ("new_class_accuracy", "old_accuracy_before", "old_accuracy_after", "novelty_auroc", "novelty_auroc_stream", "adapt_s", "retrain_new_class_accuracy", "retrain_old_accuracy", "retrain_s")
    mean = {k: float(np.mean([r[k] for r in rows])) for k in keys}
    mean["old_accuracy_drop"] = mean["old_accuracy_before"] - mean["old_accuracy_after"]
    first_mean = {k: float(np.mean([r[k] for r in firsts])) for k in ("new_class_accuracy", "old_accuracy_after", "adapt_s")}
    report = {
        "rows": rows,
        "mean": mean,
        "first_minute": {"rows": firsts, "mean": first_mean},
        "curves": curves,
        "memory_sweep": memory_sweep(root, terrains, MEMORY_SIZES),
        "model": "haptr2-light",
        "features": "spectrogram",
        "seed": SEED,
        "cpu": cpu(),
        "command": "docs/results/regenerate.sh adapt",
    }
    os.makedirs(out, exist_ok=True)
    with open(os.path.join(out, "report.json"), "w") as f:
        json.dump(report, f, indent=2)
    # Accuracy against adaptation windows: new terrain (solid) and known terrains, per left-out terrain.
    series = []
    for left, curve in curves.items():
        series.append((f"{left}: new", [(c["adapt_windows"], c["new_class_accuracy"]) for c in curve]))
        series.append((f"{left}: known", [(c["adapt_windows"], c["old_accuracy"]) for c in curve]))
    _native.line_chart(os.path.join(out, "accuracy-vs-windows.png"), "Adapting HAPTR2-Light to a new terrain", "adaptation windows", "accuracy", series, (0.0, 1.0))
    lines = [
        "# Adapt on the robot: leave one terrain out, learn it from a minute of driving",
        "",
        "HAPTR2-Light with the spectrogram front-end, trained on three terrains; the fourth is learnt",
        "with `partial_fit` (the library call of `touchstone adapt`) from at most 12 of its 5 s",
        "partitions (a minute of driving) and at most half, drawn as the CV draws groups; tested on",
        "its other partitions and on 20 % of the known terrains' partitions. Command:",
        f"`{report['command']}` (times on {cpu()}).",
        "",
        "| new terrain | adapt windows (s of driving) | adapt s | new-class acc | known acc before → after | novelty AUROC (window / stream) | retrain: new / known acc, s |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['class']} | {r['adapt_windows']} ({r['adapt_driving_s']:.0f}) | {r['adapt_s']:.2f} | {r['new_class_accuracy']:.3f} | "
            f"{r['old_accuracy_before']:.3f} → {r['old_accuracy_after']:.3f} | {r['novelty_auroc']:.3f} / {r['novelty_auroc_stream']:.3f} | "
            f"{r['retrain_new_class_accuracy']:.3f} / {r['retrain_old_accuracy']:.3f}, {r['retrain_s']:.1f} |"
        )
    lines.append(
        f"| **mean** | | {mean['adapt_s']:.2f} | {mean['new_class_accuracy']:.3f} | {mean['old_accuracy_before']:.3f} → {mean['old_accuracy_after']:.3f} | "
        f"{mean['novelty_auroc']:.3f} / {mean['novelty_auroc_stream']:.3f} | {mean['retrain_new_class_accuracy']:.3f} / {mean['retrain_old_accuracy']:.3f}, {mean['retrain_s']:.1f} |"
    )
    lines += [
        "",
        "Novelty AUROC: the base model's score, the left-out terrain's windows against the known ones'",
        "held-out windows. `window`: each window's own (`novelty_auroc`, the issue's figure); `stream`:",
        f"its log averaged over the last {STREAM_SPAN} windows of its 5 s partition (`novelty_auroc_stream`), what",
        "`predict --stream`, the bag replay, `ros2 node` and Python's `Stream` judge by default.",
        "",
        "The first minute in recording order instead (a robot that has just driven onto the terrain):",
        "",
        "| new terrain | adapt windows | adapt s | new-class acc | known acc after |",
        "|---|---|---|---|---|",
    ]
    for r in firsts + [dict(first_mean, **{"class": "**mean**", "adapt_windows": ""})]:
        lines.append(f"| {r['class']} | {r['adapt_windows']} | {r['adapt_s']:.2f} | {r['new_class_accuracy']:.3f} | {r['old_accuracy_after']:.3f} |")
    lines += [
        "",
        f"The exemplar memory's size (`train --exemplars N`, windows per class; {DEFAULT_MEMORY} by default) against",
        "what adaptation keeps and the base's novelty score, each left-out terrain, default options:",
        "",
        "| windows per class | memory (MB) | new-class acc | known-class drop (points) | novelty AUROC | adapt s |",
        "|---|---|---|---|---|---|",
    ]
    for r in report["memory_sweep"]:
        lines.append(
            f"| {r['per_class']} | {r['memory_bytes'] / 1e6:.1f} | {r['new_class_accuracy']:.3f} | {100 * r['old_accuracy_drop']:.1f} | "
            f"{r['novelty_auroc']:.3f} | {r['adapt_s']:.2f} |"
        )
    lines += [
        "",
        "A larger memory forgets less but fences the new terrain in more tightly, and costs folder",
        f"size. The novelty score reads the first {SCORED_PER_CLASS} windows of each class whatever the",
        "memory's size (the factor does worse on more), so a prediction's cost stops growing there.",
        "",
        "![accuracy against adaptation windows](accuracy-vs-windows.png)",
        "",
    ]
    with open(os.path.join(out, "README.md"), "w") as f:
        f.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
