"""The sweeps behind `adapt`'s defaults (issue 35): the exemplar memory's size (`train
--exemplars`, windows per class), the adaptation's length (`--epochs`; the default is about
`AUTO_STEPS` optimiser steps) and the distillation onto the replay (`--distill`), each over five
seeds of docs/results/adapt-seeds' study. For every seed and every left-out terrain of the
wheeled-robot set: HAPTR2-Light (spectrogram front-end) trained on the other three with each
memory size (the network is the same for every size: only the memory differs), then adapted on
the left-out terrain's adaptation partitions with each setting, tested on its remaining
partitions and on the held-out partitions of the known terrains.

    docs/results/regenerate.sh adapt-sweep
    (= RAYON_NUM_THREADS=1 python docs/results/adapt_sweep.py ../shared/data/vulpi_terrain docs/results/adapt-sweep;
     `adapt_sweep.py --render docs/results/adapt-sweep` redraws the picture and README from its report.json)
"""
import copy
import json
import os
import sys

import numpy as np

import touchstone as ts
from touchstone import _native

import adapt_loco as study  # the splits and the accuracy, exactly as the adaptation studies read them
from novelty_loco import cpu

SEEDS = (0, 1, 2, 3, 4)
# (name, windows per class in the memory, adapt options); the first is the default.
SETTINGS = (
    ("default: memory 256, about 3,000 steps", 256, {}),
    ("memory 256, 80 epochs", 256, {"epochs": 80}),
    ("memory 256, 120 epochs", 256, {"epochs": 120}),
    ("memory 256, no distillation", 256, {"distill": 0.0}),
    ("memory 128, 120 epochs (the default before)", 128, {"epochs": 120}),
    ("memory 128, about 3,000 steps", 128, {}),
    ("memory 512, about 3,000 steps", 512, {}),
)
KEYS = ("new_class_accuracy", "old_accuracy_drop", "epochs", "adapt_s")


def adapt(base, X, y, groups, options):
    """`partial_fit` with `options` (`touchstone adapt`'s flags: `epochs`, `distill`) beside the
    defaults, through the estimator's `adapt_*` parameters."""
    adapted = copy.deepcopy(base).set_params(**{f"adapt_{k}": v for k, v in options.items()})
    return adapted.partial_fit(X, y, groups=groups)


def one_seed(root, terrains, seed):
    study.SEED = seed
    rows = []
    for left in terrains:
        known, unseen, test, _first, adapt_mask = study.split(root, terrains, left)
        Xa, ya, ga = unseen.X[adapt_mask], unseen.y[adapt_mask], unseen.groups[adapt_mask]
        Xn, yn = unseen.X[~adapt_mask], unseen.y[~adapt_mask]
        Xk, yk = known.X[test], known.y[test]
        bases = {}
        for per_class in sorted({s[1] for s in SETTINGS}):
            base = ts.HaptrClassifier(variant="haptr2", modalities=study.MODALITIES, features="spectrogram", random_state=seed, exemplars=per_class)
            bases[per_class] = base.fit(known.X[~test], known.y[~test], groups=known.groups[~test])
        for name, per_class, options in SETTINGS:
            base = bases[per_class]
            before = study.accuracy(base, Xk, yk)
            adapted = adapt(base, Xa, ya, ga, options)
            record = adapted.model_.manifest()["adaptations"][-1]
            row = {"seed": seed, "class": left, "setting": name, "per_class": per_class, **options,
                   "old_accuracy_before": before, "new_class_accuracy": study.accuracy(adapted, Xn, yn),
                   "old_accuracy_drop": 100 * (before - study.accuracy(adapted, Xk, yk)),
                   "epochs": record["epochs"], "adapt_s": round(record["adapt_s"], 2)}
            print(json.dumps(row), flush=True)
            rows.append(row)
    return rows


def main(root, out):
    terrains = sorted(c for c in os.listdir(root) if os.path.isdir(os.path.join(root, c)))
    rows = [r for seed in SEEDS for r in one_seed(root, terrains, seed)]
    summary = []
    for name, per_class, options in SETTINGS:
        mine = [r for r in rows if r["setting"] == name]
        per_seed = {k: [float(np.mean([r[k] for r in mine if r["seed"] == s])) for s in SEEDS] for k in KEYS}
        summary.append({"setting": name, "per_class": per_class, "options": options,
                        **{k: {"mean": float(np.mean(v)), "sd": float(np.std(v, ddof=1)), "per_seed": v} for k, v in per_seed.items()},
                        "adapt_s_max": max(r["adapt_s"] for r in mine)})
    report = {"rows": rows, "settings": summary, "seeds": list(SEEDS), "model": "haptr2-light", "features": "spectrogram", "cpu": cpu(),
              "command": "docs/results/regenerate.sh adapt-sweep"}
    os.makedirs(out, exist_ok=True)
    with open(os.path.join(out, "report.json"), "w") as f:
        json.dump(report, f, indent=2)
    render(report, out)


def render(report, out):
    """The picture and README.md of a report (`--render`: again, from `out/report.json`)."""
    rows, summary = report["rows"], report["settings"]
    # The memory's size at the default length: what the new terrain gains against what the known ones keep.
    at_default = sorted((s for s in summary if not s["options"]), key=lambda s: s["per_class"])
    known_after = lambda s: float(np.mean([r["old_accuracy_before"] - r["old_accuracy_drop"] / 100 for r in rows if r["setting"] == s["setting"]]))
    known_before = float(np.mean([r["old_accuracy_before"] for r in rows if r["setting"] == at_default[0]["setting"]]))
    series = [("new terrain", [(s["per_class"], s["new_class_accuracy"]["mean"]) for s in at_default]),
              ("known terrains after", [(s["per_class"], known_after(s)) for s in at_default]),
              ("known terrains before", [(s["per_class"], known_before) for s in at_default])]
    _native.line_chart(os.path.join(out, "memory-size.png"), "Adapting HAPTR2-Light: the exemplar memory's size (five seeds)",
                       "memory windows per class", "accuracy", series, (0.8, 1.0))
    md = [
        "# The sweeps behind `adapt`'s defaults",
        "",
        "docs/results/adapt-seeds' study (issue 35; seeds " + ", ".join(map(str, report["seeds"])) + ", every terrain left out in turn) with",
        "each setting of the exemplar memory's size (windows per class kept at `train`), the adaptation's",
        "length and the distillation. Means ± sd over the seeds of each seed's mean over the four",
        "terrains. The floors are new-class accuracy ≥ 0.85 and known-class drop ≤ 2 points. Command:",
        "`docs/results/regenerate.sh adapt-sweep` (" + report["cpu"] + ").",
        "",
        "| setting | new-class acc | known-class drop (points) | per seed | epochs | adapt s (mean / max) |",
        "|---|---|---|---|---|---|",
        *[f"| {s['setting']} | {s['new_class_accuracy']['mean']:.3f} ± {s['new_class_accuracy']['sd']:.3f} | "
          f"{s['old_accuracy_drop']['mean']:.1f} ± {s['old_accuracy_drop']['sd']:.1f} | "
          + " / ".join(f"{v:.1f}" for v in s["old_accuracy_drop"]["per_seed"])
          + f" | {s['epochs']['mean']:.0f} | {s['adapt_s']['mean']:.1f} / {s['adapt_s_max']:.1f} |" for s in summary],
        "",
        "![accuracy against the memory's size](memory-size.png)",
        "",
        "`adapt s` is each adaptation's wall time on one thread, taken while the machine's other core",
        "may have been busy: docs/results/adapt gives seed 0's on a quiet machine. The seed moves the",
        "drop by more than most settings do: compare settings seed by seed (`per seed`).",
        "",
    ]
    with open(os.path.join(out, "README.md"), "w") as f:
        f.write("\n".join(md))


if __name__ == "__main__":
    if sys.argv[1] == "--render":
        render(json.load(open(os.path.join(sys.argv[2], "report.json"))), sys.argv[2])
    else:
        main(sys.argv[1], sys.argv[2])
