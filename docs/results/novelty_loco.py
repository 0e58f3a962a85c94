"""Unknown terrain, before any adaptation (issue 35's novelty protocol): for each terrain of the
wheeled-robot set in turn, HAPTR2-Light with the spectrogram front-end (the best recipe) is
trained on the other three; its novelty score must tell the left-out terrain's windows from
held-out windows of the known ones. Two kinds of known windows are held out (seeded):

* one whole run of each known terrain recorded in several (`other runs`: another stretch of
  driving, as the robot meets known ground again), and
* 20 % of the 5 s partitions of the remaining runs (`held-out partitions`, as the adaptation
  studies hold out), so no partition is both trained on and tested.

The estimator is fitted with the partitions as `groups`, as `touchstone train` splits a `vulpi:`
spec: its validation split is whole partitions, and its threshold is set on them scored as new
recordings (each against the memory without its own run's windows).

Scores side by side, from the same model: its novelty score (what `touchstone predict` reports
as `novelty`: the memory's local outlier factor), the energy of the logits and the memory's
factor alone, and one minus the largest softmax probability (the usual baseline). The `unknown`
rates use the threshold `train` calibrated on its own validation split to 5 %.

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
        run = np.array([g.rsplit("/", 1)[0] for g in known.groups])
        other_run = np.zeros(len(known), dtype=bool)
        test = np.zeros(len(known), dtype=bool)
        for c in known.class_names:
            runs = sorted(np.unique(run[known.y == c]))
            if len(runs) >= 2:
                other_run |= run == rng.choice(runs)
            parts = np.unique(known.groups[(known.y == c) & ~other_run])
            held = rng.choice(parts, size=max(1, round(0.2 * len(parts))), replace=False)
            test |= (known.y == c) & np.isin(known.groups, held)
        train = ~test & ~other_run
        modalities = ",".join(f"{m}:{c[0]}-{c[-1]}" for m, c in known.modalities)
        clf = ts.HaptrClassifier(variant="haptr2", modalities=modalities, features="spectrogram", random_state=0)
        start = time.perf_counter()
        clf.fit(known.X[train], known.y[train], groups=known.groups[train])
        train_s = time.perf_counter() - start
        calibration = clf.model_.manifest()["novelty"]
        threshold = clf.model_.novelty_threshold
        x_known, x_new, x_other = known.X[test], unseen.X, known.X[other_run]
        energy = np.concatenate([clf.novelty_score(x_known), clf.novelty_score(x_new)])
        parts = [clf.model_.novelty_parts(x) for x in (x_known, x_new)]
        energy_alone = np.concatenate([p[0] for p in parts])
        distance_alone = np.concatenate([p[1] for p in parts])
        msp = 1.0 - np.concatenate([clf.predict_proba(x_known).max(axis=1), clf.predict_proba(x_new).max(axis=1)])
        is_new = np.concatenate([np.zeros(len(x_known), bool), np.ones(len(x_new), bool)])
        other = clf.novelty_score(x_other)
        row = {
            "class": left,
            "known_test_windows": int(len(x_known)),
            "other_run_windows": int(len(x_other)),
            "other_runs": sorted(np.unique(run[other_run]).tolist()),
            "unseen_windows": int(len(x_new)),
            "known_accuracy": float(np.mean(clf.predict(x_known) == known.y[test])),
            "other_runs_accuracy": float(np.mean(clf.predict(x_other) == known.y[other_run])) if len(x_other) else float("nan"),
            "novelty_auroc": float(roc_auc_score(is_new, energy)),
            "novelty_auroc_other_runs": float(roc_auc_score(np.r_[np.zeros(len(x_other), bool), np.ones(len(x_new), bool)], np.r_[other, energy[is_new]])),
            "msp_auroc": float(roc_auc_score(is_new, msp)),
            "energy_auroc": float(roc_auc_score(is_new, energy_alone)),
            "memory_distance_auroc": float(roc_auc_score(is_new, distance_alone)),
            "score": calibration["score"],
            "threshold": float(threshold),
            "calibration_samples": calibration["calibration_samples"],
            "held_out_recording_samples": calibration["held_out_recording_samples"],
            "unknown_rate_unseen": float(np.mean(energy[is_new] > threshold)),
            "unknown_rate_known": float(np.mean(energy[~is_new] > threshold)),
            "unknown_rate_other_runs": float(np.mean(other > threshold)),
            "train_s": round(train_s, 1),
        }
        print(json.dumps(row), flush=True)
        rows.append(row)
    keys = ("known_accuracy", "other_runs_accuracy", "novelty_auroc", "novelty_auroc_other_runs", "energy_auroc", "memory_distance_auroc", "msp_auroc",
            "unknown_rate_unseen", "unknown_rate_known", "unknown_rate_other_runs")
    mean = {k: float(np.mean([r[k] for r in rows])) for k in keys}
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
        "| left out | known accuracy: partitions / other runs | AUROC novelty score: partitions / other runs | AUROC energy | AUROC 1 − max p | unknown: new | unknown: known partitions | unknown: known other runs | train s |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows + [dict(mean, **{"class": "**mean**", "train_s": ""})]:
        lines.append(
            f"| {r['class']} | {r['known_accuracy']:.3f} / {r['other_runs_accuracy']:.3f} | {r['novelty_auroc']:.3f} / {r['novelty_auroc_other_runs']:.3f} | "
            f"{r['energy_auroc']:.3f} | {r['msp_auroc']:.3f} | "
            f"{r['unknown_rate_unseen']:.2f} | {r['unknown_rate_known']:.2f} | {r['unknown_rate_other_runs']:.2f} | {r['train_s']} |"
        )
    held = ", ".join(f"{r['class']}: {', '.join(r['other_runs'])}" for r in rows)
    lines += [
        "",
        "The novelty score is `memory-lof` (model.json's `novelty.score`): the local outlier factor of",
        "the window's spectral signature (Welch log-power spectra over 8, 16 and 32-step segments, mean",
        "and log std, per channel; every entry standardised over the exemplar memory and weighted by",
        "how well it separates the memory's terrains) among the memory's windows, 10 neighbours. The",
        "energy only sees what the network learnt to tell apart. One seed: over five, and the other",
        "candidates, see [novelty-scores](../novelty-scores/README.md).",
        "",
        "Known windows are held out two ways: 20 % of the partitions of the training runs, and one",
        f"whole run of each terrain recorded in several (`other runs`; left out → held: {held}).",
        "The estimator is fitted with the partitions as `groups`, so its validation split is whole",
        "partitions, each scored against the memory without its own run's windows",
        "(`held_out_recording_samples` of `calibration_samples` in report.json; dirt road, recorded in one",
        "run, keeps its run's windows). The threshold is set to 5 % on them; `unknown: known other",
        "runs` is what a robot meeting known ground again would see.",
    ]
    with open(os.path.join(out, "README.md"), "w") as f:
        f.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
