#!/usr/bin/env python3
"""docs/results/terrain.md from the reports under docs/results/ (run by `regenerate.sh terrain`).

    terrain_table.py table                     the Markdown page, on stdout
    terrain_table.py rows IMU.csv PRO.csv N    N raw rows (IMU clock, wheel linearly resampled) for `predict --stream`
    terrain_table.py latency STREAM.jsonl      median / p99 of `predict --stream`'s latency_us, as JSON

Standard library only. Every figure is read from a report; the published rows are the figures
`../shared/data/README.md` quotes from BorealTC's `metrics/` (LaRocque et al. 2024).
"""
import bisect
import collections
import csv
import json
import os
import statistics
import sys

R = os.path.dirname(os.path.abspath(__file__))

# (method, input, accuracy %) as published on the same data and protocol (1.7 s windows, 5-fold).
PUBLISHED = [
    ("CNN (BorealTC)", "Hamming-windowed spectrogram", 94.12),
    ("CNN (Vulpi et al., re-implemented)", "spectrogram", 92.21),
    ("Mamba (BorealTC, best)", "raw", 86.76),
    ("SVM (BorealTC)", "statistical moments", 83.82),
    ("LSTM (BorealTC)", "raw", 80.49),
    ("CLSTM (BorealTC)", "raw", 79.22),
]


def load(path):
    with open(os.path.join(R, path)) as f:
        return json.load(f)


def weakest(classes):
    return collections.Counter(classes).most_common(1)[0][0] if classes else "-"


def cv_row(path):
    """A `cv` report as (accuracy %, SD, Acc_min %, weakest class, params, latency µs, train s per fold)."""
    r = load(path)
    folds = r["folds"]
    train = statistics.mean(f["training"]["train_s"] for f in folds)
    return (100 * r["mean_accuracy"], 100 * r["sd_accuracy"], 100 * r["mean_acc_min"], weakest([f["acc_min_class"] for f in folds]),
            r["params"], r["latency_us"]["median"], train)


def compare_rows(path):
    """Each method row of a `compare` report, by name."""
    out = {}
    for m in load(path)["methods"]:
        out[m["name"]] = (100 * m["accuracy"], 100 * m["accuracy_sd"], 100 * m["acc_min"], weakest([f["acc_min_class"] for f in m["folds"]]),
                          m["params"], m["latency_us"]["median"], m["train_s"])
    return out


def fmt(label, inp, row, source):
    acc, sd, amin, cls, params, lat, train = row
    return f"| {label} | {inp} | **{acc:.2f}** ± {sd:.2f} | {amin:.1f} ({cls}) | {params:,} | {lat:.0f} | {train:.0f} | [{source}]({source}) |"


def seeds(prefix, seeds_paths):
    accs = [100 * load(p)["mean_accuracy"] for p in seeds_paths]
    mins = [100 * load(p)["mean_acc_min"] for p in seeds_paths]
    per = ", ".join(f"{a:.2f}" for a in accs)
    return f"| {prefix} | {per} | **{statistics.mean(accs):.2f}** ± {statistics.stdev(accs):.2f} | {statistics.mean(mins):.1f} |"


def table():
    spec = "spectrogram (7 frames × 10 ch × 11 bins)"
    best = "terrain-best/report.json"
    h2 = lambda s: best if s == 42 else f"terrain/haptr2-light-spectrogram-s{s}/report.json"  # noqa: E731
    last = lambda s: f"terrain/haptr2-light-spectrogram-last-s{s}/report.json"  # noqa: E731
    cnn = lambda s: f"terrain/cnn-spectrogram-s{s}/report.json"  # noqa: E731
    comp = compare_rows("compare-vulpi/report.json")
    lines = [
        "# Wheeled-robot terrain: every method on the published protocol",
        "",
        "Vulpi et al.'s wheeled-UGV terrain set (`../shared/data/vulpi_terrain`: IMU at 50 Hz, wheel",
        "velocities and currents at 15 Hz resampled onto the IMU clock; 4 classes), cut as published:",
        "5 s partitions as groups, 1.7 s windows every 0.1 s inside them, grouped and stratified 5-fold",
        "CV (seed 42: every row below sees the same folds, the fusion rows with the wheel at its own",
        "rate). Accuracy is the mean ± SD over the 5 test folds; Acc_min the mean over folds of the",
        "worst class's recall, with the class most often worst. Latency: median single-window",
        "inference on the fast path, one core of this machine (the network; the spectrogram front-end",
        "adds little, see streaming below). Train s: per fold, one core.",
        "",
        "Regenerate: `docs/results/regenerate.sh terrain-best` (the best row) then",
        "`docs/results/regenerate.sh terrain` (the rest of this page, from the reports). The raw-input",
        "rows come from `regenerate.sh vulpi` and `regenerate.sh fusion`.",
        "",
        "| method | input | accuracy % | Acc_min % (class) | params | latency µs | train s | report |",
        "|---|---|---|---|---|---|---|---|",
        fmt("**HAPTR2-Light** (`--features spectrogram`)", spec + ", modalities imu / wheel", cv_row(best), best),
        fmt("HAPTR2-Light, bands as modalities", spec + ", 11 bands", cv_row("terrain/haptr2-light-spectrogram-band-s42/report.json"),
            "terrain/haptr2-light-spectrogram-band-s42/report.json"),
        fmt("HAPTR2-Light, last epoch (`--keep-epoch last`)", spec, cv_row(last(42)), last(42)),
        fmt("`cnn-spectrogram` (Vulpi / BorealTC CNN)", spec, cv_row(cnn(42)), cnn(42)),
        fmt("`cnn-spectrogram` through `compare`", spec, compare_rows("terrain/compare-cnn-spectrogram/report.json")["cnn-spectrogram"],
            "terrain/compare-cnn-spectrogram/report.json"),
    ]
    for name, label in [("fusion-mid", "fusion-mid"), ("fusion-late", "fusion-late"), ("fusion-moe", "fusion-moe"), ("fusion-lmf", "fusion-lmf")]:
        p = f"fusion-cv-{'vulpi'}-{name.split('-')[1]}/report.json"
        lines.append(fmt(label, "raw, wheel at its own rate", cv_row(p), p))
    for name in ["minirocket", "rocket", "rocket-per-channel", "tcn-base", "tcn-light", "knn-dtw-band", "knn-dtw", "1nn-dtw"]:
        if name in comp:
            lines.append(fmt(f"`{name}`", "raw", comp[name], "compare-vulpi/report.json"))
    lines.append(fmt("HAPTR2-Light", "raw (85 steps × 10 ch)", cv_row("vulpi-haptr2-light-cv5/report.json"), "vulpi-haptr2-light-cv5/report.json"))
    lines.append(fmt("`haptr-light`", "raw", compare_rows("compare-vulpi-haptr/report.json")["haptr-light"], "compare-vulpi-haptr/report.json"))
    lines += ["", "Published on the same data and protocol (BorealTC's `metrics/`; accuracy only):", "",
              "| method | input | accuracy % |", "|---|---|---|"]
    lines += [f"| {m} | {i} | {a:.2f} |" for m, i, a in PUBLISHED]
    c42 = load(cnn(42))
    lines += [
        "",
        "**The published CNN, reproduced.** `cnn-spectrogram` is BorealTC's `CNNTerrain` (1 × 1",
        "convolution over the 10 sensor channels, BatchNorm2d, 3 filters of 3 × 3, ReLU, flatten,",
        "linear) on BorealTC's Hamming spectrogram (0.4 s frames every 0.2 s, single-sided",
        f"amplitudes): {100 * c42['mean_accuracy']:.2f} % against the published 94.12 %, "
        f"{94.12 - 100 * c42['mean_accuracy']:.2f} points below. Differences of protocol that remain:",
        "BorealTC computes the wheel spectrogram at its own 15 Hz (6-sample frames, 4 bins repeated",
        "up to 11) where ours is of the wheel resampled linearly onto the IMU clock; BorealTC",
        "balances the classes by giving each class its own window stride (\"homogeneous",
        "augmentation\") where ours keeps every window at 0.1 s and weights the loss by inverse class",
        "frequency; BorealTC trains with AdamW at 5e-3, batch 10, a plateau schedule and early",
        "stopping after 8 checks, ours with the training loop's defaults (AdamW 1e-3, batch 32,",
        "one cosine over up to 30 epochs, early stopping after 10 without a better validation loss,",
        "the best validation epoch kept). Their folds are drawn with",
        "scikit-learn's `StratifiedKFold(random_state=21)` over partitions, ours by Touchstone's",
        "grouped stratified split: the same kind of folds, not the same ones.",
        "",
        "**Nothing was tuned on the test folds.** The winning configuration is the first one",
        "tried: the published front-end with every option at its default and HAPTR2-Light with every",
        "training setting at its default. Bands as modalities and the last epoch were measured after",
        "it and are shown, not chosen.",
        "",
        "## Seeds",
        "",
        "`--seed` draws the folds, the validation hold-out, the initial weights and the batches, so each",
        "seed is a different 5-fold partition of the same groups. Mean ± SD across seeds of the 5-fold",
        "means:",
        "",
        "| configuration | seed 42, 1, 2 | mean ± SD % | Acc_min % (mean) |",
        "|---|---|---|---|",
        seeds("HAPTR2-Light, spectrogram (best epoch)", [h2(s) for s in (42, 1, 2)]),
        seeds("HAPTR2-Light, spectrogram (last epoch)", [last(s) for s in (42, 1, 2)]),
        seeds("`cnn-spectrogram`", [cnn(s) for s in (42, 1, 2)]),
        "",
        "## How the epoch is chosen, fold by fold",
        "",
        "The recipe keeps the epoch with the lowest validation loss on a grouped 15 % hold-out of the",
        "training folds (never a test fold), after 30 epochs of SGDR (cycles of 4, 8 and 16 epochs,",
        "then 2 more). Against the last epoch of the same run (`--keep-epoch last`), fold by fold:",
        "",
        "| seed | fold | best epoch | accuracy, best epoch | accuracy, last epoch | difference |",
        "|---|---|---|---|---|---|",
    ]
    diffs = []
    for s in (42, 1, 2):
        b, l_ = load(h2(s)), load(last(s))
        for i, (fb, fl) in enumerate(zip(b["folds"], l_["folds"])):
            d = 100 * (fb["accuracy"] - fl["accuracy"])
            diffs.append(d)
            lines.append(f"| {s} | {i + 1} | {fb['training']['best_epoch']} of {fb['training']['epochs_run']} | {100 * fb['accuracy']:.2f} | "
                         f"{100 * fl['accuracy']:.2f} | {d:+.2f} |")
    worst_best = min(100 * f["accuracy"] for s in (42, 1, 2) for f in load(h2(s))["folds"])
    worst_last = min(100 * f["accuracy"] for s in (42, 1, 2) for f in load(last(s))["folds"])
    lines += [
        "",
        f"The choice moves a fold by {min(diffs):+.2f} to {max(diffs):+.2f} points (mean {statistics.mean(diffs):+.2f}); the weakest fold",
        f"is {worst_best:.2f} % with the best epoch and {worst_last:.2f} % with the last, so no fold is rescued or sunk by it.",
        "",
    ]
    lat = load("terrain/stream-latency.json")
    lines += [
        "## Streaming",
        "",
        f"`predict --stream` on raw rows (85-row window, 10 channels) with a terrain-best fold model:",
        f"median {lat['median_us']:.0f} µs, p99 {lat['p99_us']:.0f} µs per window over {lat['windows']} windows, spectrogram",
        "front-end, standardisation and network included (one core). The front-end and its settings are",
        "stored in `model.json`; `predict` and `predict --stream` apply them to raw rows (tested:",
        "streaming equals offline prediction of the same windows).",
        "",
    ]
    return "\n".join(lines)


def rows(imu_path, pro_path, n):
    """Raw rows as the `vulpi` loader builds them: IMU rows, wheel linearly resampled onto their clock."""
    def read(p):
        with open(p) as f:
            r = csv.DictReader(f)
            return [{k: float(v) for k, v in row.items()} for row in r]
    imu, pro = read(imu_path), read(pro_path)
    pt = [p["time"] for p in pro]
    out = []
    for row in imu[:n]:
        t = row["time"]
        j = min(max(bisect.bisect_right(pt, t), 1), len(pt) - 1)
        a, b = pro[j - 1], pro[j]
        w = 0.0 if b["time"] == a["time"] else min(max((t - a["time"]) / (b["time"] - a["time"]), 0.0), 1.0)
        wheel = [a[k] + w * (b[k] - a[k]) for k in ("velL", "velR", "curL", "curR")]
        out.append(",".join(repr(v) for v in [row[k] for k in ("wx", "wy", "wz", "ax", "ay", "az")] + wheel))
    return "\n".join(out)


def latency(path):
    with open(path) as f:
        lat = sorted(json.loads(line)["latency_us"] for line in f if line.strip())
    return {"windows": len(lat), "median_us": statistics.median(lat), "p99_us": lat[min(len(lat) - 1, int(0.99 * len(lat)))]}


if __name__ == "__main__":
    what = sys.argv[1] if len(sys.argv) > 1 else "table"
    if what == "table":
        print(table())
    elif what == "rows":
        print(rows(sys.argv[2], sys.argv[3], int(sys.argv[4])))
    elif what == "latency":
        print(json.dumps(latency(sys.argv[2]), indent=1))
    else:
        sys.exit(f"terrain_table.py: unknown command {what!r} (table, rows, latency)")
