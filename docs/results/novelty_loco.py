"""Unknown terrain, before any adaptation (issue 35's novelty protocol): for each terrain of the
wheeled-robot set in turn, HAPTR2-Light with the spectrogram front-end (the best recipe) is
trained on the other three; its novelty score must tell the left-out terrain's windows from
held-out windows of the known ones. The known terrains are split by 5 s partition (20 % of each
terrain's partitions held out, seeded), so no partition is both trained on and tested.

Scores side by side, from the same model: its novelty score (what `touchstone predict` reports
as `novelty`: the energy of the logits plus the distance to the exemplar memory), each of those
two alone, and one minus the largest softmax probability (the usual baseline). The `unknown` rates use the threshold `train` calibrated on its own validation split.

    RAYON_NUM_THREADS=1 python docs/results/novelty_loco.py ../shared/data/vulpi_terrain docs/results/novelty-loco
"""
import json
import os
import sys
import tempfile
import time

import numpy as np
from sklearn.metrics import roc_auc_score

import touchstone as ts


def vulpi(root, keep):
    """The terrain set restricted to the terrains `keep` (a folder of links to their folders)."""
    with tempfile.TemporaryDirectory() as d:
        for c in keep:
            os.symlink(os.path.abspath(os.path.join(root, c)), os.path.join(d, c))
        return ts.load(f"vulpi:{d}")


def cpu():
    """The CPU's model name and whether it has AVX-512 (the fast path's kernels differ)."""
    info = open("/proc/cpuinfo").read()
    name = next((l.split(":", 1)[1].strip() for l in info.splitlines() if l.startswith("model name")), "unknown CPU")
    return f"{name}, {'AVX-512' if ' avx512f' in info else 'AVX2'}, one thread (RAYON_NUM_THREADS=1)"


def main(root, out):
    terrains = sorted(c for c in os.listdir(root) if os.path.isdir(os.path.join(root, c)))
    rows = []
    for left in terrains:
        known = vulpi(root, [c for c in terrains if c != left])
        unseen = vulpi(root, [left])
        rng = np.random.default_rng(0)
        test = np.zeros(len(known), dtype=bool)
        for c in known.class_names:
            parts = np.unique(known.groups[known.y == c])
            held = rng.choice(parts, size=max(1, round(0.2 * len(parts))), replace=False)
            test |= (known.y == c) & np.isin(known.groups, held)
        modalities = ",".join(f"{m}:{c[0]}-{c[-1]}" for m, c in known.modalities)
        clf = ts.HaptrClassifier(variant="haptr2", modalities=modalities, features="spectrogram", random_state=0)
        start = time.perf_counter()
        clf.fit(known.X[~test], known.y[~test])
        train_s = time.perf_counter() - start
        threshold = clf.model_.novelty_threshold
        x_known, x_new = known.X[test], unseen.X
        energy = np.concatenate([clf.novelty_score(x_known), clf.novelty_score(x_new)])
        parts = [clf.model_.novelty_parts(x) for x in (x_known, x_new)]
        energy_alone = np.concatenate([p[0] for p in parts])
        distance_alone = np.concatenate([p[1] for p in parts])
        msp = 1.0 - np.concatenate([clf.predict_proba(x_known).max(axis=1), clf.predict_proba(x_new).max(axis=1)])
        is_new = np.concatenate([np.zeros(len(x_known), bool), np.ones(len(x_new), bool)])
        row = {
            "class": left,
            "known_test_windows": int(len(x_known)),
            "unseen_windows": int(len(x_new)),
            "known_accuracy": float(np.mean(clf.predict(x_known) == known.y[test])),
            "novelty_auroc": float(roc_auc_score(is_new, energy)),
            "msp_auroc": float(roc_auc_score(is_new, msp)),
            "energy_auroc": float(roc_auc_score(is_new, energy_alone)),
            "memory_distance_auroc": float(roc_auc_score(is_new, distance_alone)),
            "score": clf.model_.manifest()["novelty"]["score"],
            "threshold": float(threshold),
            "unknown_rate_unseen": float(np.mean(energy[is_new] > threshold)),
            "unknown_rate_known": float(np.mean(energy[~is_new] > threshold)),
            "train_s": round(train_s, 1),
        }
        print(json.dumps(row), flush=True)
        rows.append(row)
    mean = {k: float(np.mean([r[k] for r in rows])) for k in ("known_accuracy", "novelty_auroc", "energy_auroc", "memory_distance_auroc", "msp_auroc", "unknown_rate_unseen", "unknown_rate_known")}
    report = {"rows": rows, "mean": mean, "model": "haptr2-light", "features": "spectrogram", "seed": 0, "cpu": cpu()}
    os.makedirs(out, exist_ok=True)
    with open(os.path.join(out, "report.json"), "w") as f:
        json.dump(report, f, indent=2)
    lines = [
        "# Unknown terrain before adaptation: leave one terrain out",
        "",
        "HAPTR2-Light, spectrogram front-end, trained on three terrains; the fourth is new. Command:",
        "`RAYON_NUM_THREADS=1 python docs/results/novelty_loco.py ../shared/data/vulpi_terrain docs/results/novelty-loco`",
        f"(training times on {cpu()}).",
        "",
        "| left out | known accuracy | AUROC novelty score | AUROC energy | AUROC 1 − max p | unknown: new | unknown: known | train s |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows + [dict(mean, **{"class": "**mean**", "train_s": ""})]:
        lines.append(
            f"| {r['class']} | {r['known_accuracy']:.3f} | {r['novelty_auroc']:.3f} | {r['energy_auroc']:.3f} | "
            f"{r['msp_auroc']:.3f} | "
            f"{r['unknown_rate_unseen']:.2f} | {r['unknown_rate_known']:.2f} | {r['train_s']} |"
        )
    lines += [
        "",
        "The novelty score is `memory-lof` (model.json's `novelty.score`): the local outlier factor of",
        "the window's spectral signature (Welch log-power spectra over 8, 16 and 32-step segments, mean",
        "and log std, per channel; every entry standardised over the exemplar memory and weighted by",
        "how well it separates the memory's terrains) among the memory's windows, 10 neighbours. The",
        "energy only sees what the network learnt to tell apart. One seed: over five, and the other",
        "candidates, see [novelty-scores](../novelty-scores/README.md).",
        "",
        "The estimator's `fit(X, y)` receives no partitions, so the validation windows its threshold is",
        "calibrated on share partitions (overlapping windows) with its training windows: their scores",
        "are lower than those of unseen partitions, and the known terrains' held-out windows are called",
        "`unknown` more often than the 5 % the threshold was set to. `touchstone train` on a `vulpi:`",
        "spec validates on whole partitions.",
    ]
    with open(os.path.join(out, "README.md"), "w") as f:
        f.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
