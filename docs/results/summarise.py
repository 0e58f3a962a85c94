#!/usr/bin/env python3
"""Writes docs/results/README.md from the report.json / bench JSON files beside it.

Run after docs/results/regenerate.sh: python3 docs/results/summarise.py
"""
import json
import pathlib

R = pathlib.Path(__file__).resolve().parent


def load(p):
    f = R / p
    return json.loads(f.read_text()) if f.exists() else None


out = ["# Results", "",
       "All figures were measured on this project's machine kind (2-core Intel Xeon, AVX-512, no GPU),",
       "with one CPU thread (`RAYON_NUM_THREADS=1`). Each block says the exact command; "
       "`docs/results/regenerate.sh [vulpi|small|bench]` reruns them and "
       "`python3 docs/results/summarise.py` rewrites this page.", ""]

cv = load("vulpi-haptr2-light-cv5/report.json")
out += ["## HAPTR2-Light, 5-fold grouped CV on Vulpi terrain (IMU + wheel, 1.7 s windows)", "",
        "```", "touchstone cv --data vulpi:../shared/data/vulpi_terrain --model haptr2-light --folds 5 --out runs/vulpi-cv", "```", ""]
if cv:
    out += [f"**Mean accuracy {100*cv['mean_accuracy']:.2f} ± {100*cv['sd_accuracy']:.2f} %**, "
            f"mean Acc_min {100*cv['mean_acc_min']:.2f} %, {cv['params']} parameters, "
            f"single-sample latency median {cv['latency_us']['median']:.0f} µs.", "",
            "Published on the same data and protocol (5 s partitions in 5 folds, 1.7 s windows): "
            "CNN 92.21 % (Vulpi baseline re-implementation), CNN on spectrograms 94.12 % (BorealTC); "
            "SVM 83.3 %, LSTM 79.2 %, CLSTM 80.4 %.", "",
            "| fold | accuracy | Acc_min (class) | macro-F1 | test windows | best epoch / run | train s | train samples/s |",
            "|---|---|---|---|---|---|---|---|"]
    for i, f in enumerate(cv["folds"]):
        t = f.get("training") or {}
        out.append(f"| {i+1} | {f['accuracy']:.4f} | {f['acc_min']:.4f} ({f['acc_min_class']}) | {f['macro_f1']:.4f} | "
                   f"{f['n_samples']} | {t.get('best_epoch')} / {t.get('epochs_run')} | {t.get('train_s', 0):.0f} | {t.get('samples_per_s', 0):.0f} |")
    out += ["", "The run shared the 2 cores with other jobs (training the other results, builds), so its "
            "`train s` column is wall time under that load; `bench` below was measured alone.", "",
            "Details: [report](vulpi-haptr2-light-cv5/report.md), ![confusion](vulpi-haptr2-light-cv5/confusion.png)", ""]
else:
    out += ["(not yet generated)", ""]

out += ["## BasicMotions (UEA), own train/test split", "",
        "```", 'touchstone train --data "ts:../shared/data/BasicMotions?modalities=acc:0-2,gyro:3-5" --model MODEL --out runs/bm-MODEL', "```", "",
        "| model | test accuracy | Acc_min (class) | params | latency median / p99 µs | epochs (best) | train samples/s |",
        "|---|---|---|---|---|---|---|"]
for m in ["haptr-light", "haptr2-light"]:
    r = load(f"basicmotions-{m}/report.json")
    if r:
        t = r["training"]
        out.append(f"| {m} | {r['accuracy']:.4f} | {r['acc_min']:.4f} ({r['acc_min_class']}) | {r['params']} | "
                   f"{r['latency_us']['median']:.0f} / {r['latency_us']['p99']:.0f} | {t['epochs_run']} ({t['best_epoch']}) | {t['samples_per_s']:.0f} |")
out += ["", "1-NN DTW (dependent) reaches 0.975 on this split (../shared/data/README.md).", ""]

out += ["## iCub grasp, stratified 5-fold CV (10 objects, variable length 4-22 steps)", "",
        "```", "touchstone cv --data icub:../shared/data/icub_grasp --model MODEL --folds 5 --out runs/icub-MODEL", "```", "",
        "| model | mean accuracy | SD | mean Acc_min | params |", "|---|---|---|---|---|"]
for m in ["haptr-light", "haptr2-light"]:
    r = load(f"icub-{m}-cv5/report.json")
    if r:
        out.append(f"| {m} | {r['mean_accuracy']:.4f} | {r['sd_accuracy']:.4f} | {r['mean_acc_min']:.4f} | {r['params']} |")
out += ["", "1-NN on the last time step (taxels) reaches 1.00 on a fixed split (../shared/data/README.md): an easy set.", ""]

out += ["## Latency, throughput and parameters on the PUTany shape (160 steps x 6 channels, 8 classes)", "",
        "```", "touchstone bench --model MODEL --shape 160x6 --classes 8 --calls 2000 --train-batch 128 --json docs/results/bench-MODEL-160x6.json", "```", "",
        "| model | params | latency median / p99 µs | batch-256 inference samples/s | training samples/s (batch 128) | PyTorch reference (../shared/notes/python-baselines.md) |",
        "|---|---|---|---|---|---|"]
ref = {"haptr-light": "0.62 ms median, 1968 samples/s batch 256, 151 samples/s training (3443 in 22.8 s)",
       "haptr2-light": "1.06 ms median, 2033 samples/s batch 256, 148 samples/s training (3443 in 23.3 s)"}
for m in ["haptr-light", "haptr2-light"]:
    b = load(f"bench-{m}-160x6.json")
    if b:
        out.append(f"| {m} | {b['params']} | {b['latency_us']['median']:.0f} / {b['latency_us']['p99']:.0f} | {b['throughput_per_s']:.0f} | "
                   f"{(b.get('train_samples_per_s') or 0):.0f} | {ref[m]} |")
out.append("")
(R / "README.md").write_text("\n".join(out) + "\n")
print("wrote", R / "README.md")
