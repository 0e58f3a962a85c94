"""Issue 35's adaptation study over several seeds: how far the single-seed figures of
docs/results/adapt (seed 0) move when the seed changes. A seed draws the held-out known
partitions, the adaptation partitions, the networks' initialisation, the shuffles and dropout.
For every seed and every left-out terrain: HAPTR2-Light (spectrogram front-end) trained on the
other three, adapted with `partial_fit` on the left-out terrain's adaptation partitions, and
retrained from scratch on both; the rows and means of adapt_loco.py, without its curves and
memory sweep.

    docs/results/regenerate.sh adapt-seeds
    (= RAYON_NUM_THREADS=1 python docs/results/adapt_seeds.py ../shared/data/vulpi_terrain docs/results/adapt-seeds)
"""
import copy
import json
import os
import sys

import numpy as np
from sklearn.metrics import roc_auc_score

import adapt_loco as study  # the splits, the recipe and the accuracy, exactly as the study reads them
from novelty_loco import cpu

SEEDS = (0, 1, 2, 3, 4)
KEYS = ("new_class_accuracy", "old_accuracy_drop", "novelty_auroc", "novelty_auroc_stream", "energy_auroc", "memory_distance_auroc", "adapt_s", "retrain_new_class_accuracy",
        "retrain_old_accuracy_drop")


def one_seed(root, terrains, seed):
    study.SEED = seed
    rows = []
    for left in terrains:
        known, unseen, test, _first, adapt_mask = study.split(root, terrains, left)
        Xa, ya, ga = unseen.X[adapt_mask], unseen.y[adapt_mask], unseen.groups[adapt_mask]
        Xn, yn = unseen.X[~adapt_mask], unseen.y[~adapt_mask]
        Xk, yk = known.X[test], known.y[test]
        base = study.classifier()
        base.fit(known.X[~test], known.y[~test], groups=known.groups[~test])
        scores = np.concatenate([base.novelty_score(Xk), base.novelty_score(unseen.X)])
        (e_known, d_known), (e_new, d_new) = base.model_.novelty_parts(Xk), base.model_.novelty_parts(unseen.X)
        is_new = np.concatenate([np.zeros(len(Xk), bool), np.ones(len(unseen.X), bool)])
        before = study.accuracy(base, Xk, yk)
        adapted = copy.deepcopy(base).partial_fit(Xa, ya, groups=ga)
        scratch = study.classifier()
        scratch.fit(np.concatenate([known.X[~test], Xa]), np.concatenate([known.y[~test], ya]), groups=np.concatenate([known.groups[~test], ga]))
        row = {
            "seed": seed,
            "class": left,
            "adapt_windows": int(len(ya)),
            "new_class_accuracy": study.accuracy(adapted, Xn, yn),
            "old_accuracy_before": before,
            "old_accuracy_after": study.accuracy(adapted, Xk, yk),
            "old_accuracy_drop": 100 * (before - study.accuracy(adapted, Xk, yk)),
            "novelty_auroc": float(roc_auc_score(is_new, scores)),
            "novelty_auroc_stream": float(roc_auc_score(is_new, study.trailing_mean(np.log(scores), np.concatenate([known.groups[test], unseen.groups]), study.STREAM_SPAN))),
            "energy_auroc": float(roc_auc_score(is_new, np.concatenate([e_known, e_new]))),
            "memory_distance_auroc": float(roc_auc_score(is_new, np.concatenate([d_known, d_new]))),
            "adapt_s": round(adapted.model_.manifest()["adaptations"][-1]["adapt_s"], 2),
            "retrain_new_class_accuracy": study.accuracy(scratch, Xn, yn),
            "retrain_old_accuracy_drop": 100 * (before - study.accuracy(scratch, Xk, yk)),
        }
        print(json.dumps(row), flush=True)
        rows.append(row)
    return rows


def main(root, out):
    terrains = sorted(c for c in os.listdir(root) if os.path.isdir(os.path.join(root, c)))
    rows = [r for seed in SEEDS for r in one_seed(root, terrains, seed)]
    per_seed = [{"seed": s, **{k: float(np.mean([r[k] for r in rows if r["seed"] == s])) for k in KEYS}} for s in SEEDS]
    per_class = [{"class": c, **{k: float(np.mean([r[k] for r in rows if r["class"] == c])) for k in KEYS}} for c in terrains]
    over_seeds = {k: {"mean": float(np.mean([p[k] for p in per_seed])), "sd": float(np.std([p[k] for p in per_seed], ddof=1))} for k in KEYS}
    report = {"rows": rows, "per_seed": per_seed, "per_class": per_class, "over_seeds": over_seeds, "seeds": list(SEEDS), "model": "haptr2-light",
              "features": "spectrogram", "cpu": cpu(), "command": "docs/results/regenerate.sh adapt-seeds"}
    os.makedirs(out, exist_ok=True)
    with open(os.path.join(out, "report.json"), "w") as f:
        json.dump(report, f, indent=2)
    head = "| {} | new-class acc | known-class drop (points) | novelty AUROC | as a stream judges it | its energy alone | its memory distance alone | adapt s | retrain: new-class acc | retrain: known-class drop |"
    line = lambda name, p: (f"| {name} | {p['new_class_accuracy']:.3f} | {p['old_accuracy_drop']:.1f} | {p['novelty_auroc']:.3f} | {p['novelty_auroc_stream']:.3f} | {p['energy_auroc']:.3f} | "
                            f"{p['memory_distance_auroc']:.3f} | {p['adapt_s']:.2f} | {p['retrain_new_class_accuracy']:.3f} | {p['retrain_old_accuracy_drop']:.1f} |")
    md = [
        "# Adapt on the robot over five seeds",
        "",
        "docs/results/adapt's study (issue 35) for seeds " + ", ".join(map(str, SEEDS)) + " (the published page is seed 0): each",
        "seed draws other held-out and adaptation partitions and another initialisation. The floors are",
        "mean new-class accuracy ≥ 0.85, known-class drop ≤ 2 points, novelty AUROC ≥ 0.90. Command:",
        "`docs/results/regenerate.sh adapt-seeds` (" + cpu() + ").",
        "",
        head.format("seed"),
        "|---|---|---|---|---|---|---|---|---|---|",
        *[line(str(p["seed"]), p) for p in per_seed],
        "| **mean ± sd over seeds** | " + " | ".join(
            f"{over_seeds[k]['mean']:.3f} ± {over_seeds[k]['sd']:.3f}" if k not in ("old_accuracy_drop", "retrain_old_accuracy_drop", "adapt_s")
            else f"{over_seeds[k]['mean']:.{2 if k == 'adapt_s' else 1}f} ± {over_seeds[k]['sd']:.{2 if k == 'adapt_s' else 1}f}" for k in KEYS) + " |",
        "",
        "Each left-out terrain, averaged over the seeds:",
        "",
        head.format("new terrain"),
        "|---|---|---|---|---|---|---|---|---|---|",
        *[line(p["class"], p) for p in per_class],
        "",
        "The novelty score is the local outlier factor of each window among the exemplar memory's",
        "(`model.json` `novelty.score` `memory-lof`), so its AUROC is its memory part's; the energy is",
        "scored beside it. An energy AUROC under 0.5 means that the network was *more* confident on",
        "the new terrain than on the known ones. `as a stream judges it`: each window's log score averaged",
        f"over the last {study.STREAM_SPAN} windows of its 5 s partition, what `predict --stream`, the bag replay, `ros2 node`",
        "and Python's `Stream` compare with the threshold by default. `adapt s` is the wall time of each adaptation on one",
        "thread, taken while the machine's other core may have been",
        "busy: docs/results/adapt gives seed 0's on a quiet machine.",
        "",
    ]
    with open(os.path.join(out, "README.md"), "w") as f:
        f.write("\n".join(md))


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
