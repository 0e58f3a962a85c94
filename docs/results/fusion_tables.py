#!/usr/bin/env python3
"""Collects the fusion results (`regenerate.sh fusion`) into docs/results/fusion.md: CV tables
(thesis tables 7.1-7.3), BiGS V2 unseen objects, degradation heat maps as tables, the
leading-modality augmentation tables (7.4-7.6) and the MoE gate weights under each degradation."""
import json
import os
import statistics as st

R = os.path.dirname(os.path.abspath(__file__))
METHODS = ["late", "moe", "mid", "lmf"]
DATA = [("bigs", "BiGS V2 slip (ff, mf, th)"), ("icub", "iCub grasp (encoders, taxels)"), ("vulpi", "Vulpi terrain (IMU 50 Hz, wheel 15 Hz)")]
SCEN = ["N", "U", "0", "RN", "RU"]


def load(*p):
    path = os.path.join(R, *p)
    return json.load(open(path)) if os.path.exists(path) else None


def pct(mean, sd=None):
    return f"{100 * mean:.2f}" + (f" ± {100 * sd:.2f}" if sd is not None else "")


out = ["# Multi-modal fusion", "",
       "Regenerate with `docs/results/regenerate.sh fusion` (then this file with `python3 docs/results/fusion_tables.py`).",
       "Every model: one encoder per modality to a 10-d latent (series: 3 × Conv1d 64 k5 s2 → LSTM 32 → FC 128 → FC 10; "
       "static reading: MLP 128-128-10), then Late (summed per-modality logits), MoE (gate 128-64-M mixing them), "
       "Mid (concatenated latents, MLP 128) or LMF (rank 8). Default training (AdamW 1e-3, cosine, early stopping on a "
       "grouped 15 % validation split), seed 1.", ""]

out += ["## 5-fold cross-validation (accuracy %, mean ± SD over folds; grouped by object / trial / 5 s partition)", "",
        "| method | " + " | ".join(d[1] for d in DATA) + " |", "|---|" + "---|" * len(DATA)]
for m in METHODS:
    cells = []
    for key, _ in DATA:
        r = load(f"fusion-cv-{key}-{m}", "report.json")
        cells.append(f"{pct(r['mean_accuracy'], r['sd_accuracy'])} (Acc_min {pct(r['mean_acc_min'])})" if r else "—")
    out.append(f"| fusion-{m} | " + " | ".join(cells) + " |")
out.append("")

out += ["## BiGS V2 slip prediction on the 10 unseen objects (train files → test files, 1149 readings)", "",
        "1-NN on the same split: 0.686; majority class 0.51 (../shared/data/README.md).", "",
        "| method | seed 1 | seed 2 | seed 3 | mean ± SD | Acc_min (mean) |", "|---|---|---|---|---|---|"]
best = (0.0, "")
for m in METHODS:
    rs = [load(f"fusion-bigs-unseen-{m}-s{s}", "report.json") for s in (1, 2, 3)]
    if not all(rs):
        continue
    acc = [r["accuracy"] for r in rs]
    mean = st.mean(acc)
    best = max(best, (mean, m))
    out.append(f"| fusion-{m} | " + " | ".join(f"{a:.4f}" for a in acc) + f" | {mean:.4f} ± {st.stdev(acc):.4f} | {st.mean(r['acc_min'] for r in rs):.4f} |")
if best[1]:
    out += ["", f"Best mean: fusion-{best[1]} {best[0]:.4f} vs 1-NN 0.686."]
out.append("")


def subset_name(s):
    return "+".join(s["modalities"])


for key, title in DATA:
    abl = load(f"fusion-ablation-{key}", "report.json")
    lead = abl["leading_modality"] if abl else "?"
    out += [f"## {title}: degradations", ""]
    if abl:
        out += ["Modality ablation (fusion-mid trained on each modality alone, same hold-out): " +
                ", ".join(f"{'+'.join(r['modalities'])} {r['accuracy']:.4f}" for r in abl["ablation"]) +
                f"; leading modality **{lead}**.", ""]
    for m in METHODS:
        r = load(f"robustness-fusion-{key}-{m}" if key != "bigs" else f"robustness-fusion-bigs-{m}-s1", "report.json")
        if not r:
            continue
        subsets = []
        for s in r["scenarios"]:
            if subset_name(s) not in subsets:
                subsets.append(subset_name(s))
        folder = f"robustness-fusion-{key}-{m}" if key != "bigs" else f"robustness-fusion-bigs-{m}-s1"
        out += [f"### fusion-{m}: accuracy with each modality subset degraded (clean {r['clean_accuracy']:.4f}; [heat map]({folder}/heatmap.png))", "",
                "| scenario | " + " | ".join(subsets) + " |", "|---|" + "---|" * len(subsets)]
        for sc in SCEN:
            row = {subset_name(s): s["accuracy"] for s in r["scenarios"] if s["scenario"] == sc}
            if row:
                out.append(f"| {sc} | " + " | ".join(f"{row.get(x, float('nan')):.4f}" for x in subsets) + " |")
        out.append("")
        if m == "moe":
            out += [f"MoE gate weights ({', '.join(r['modalities'])}), mean over the test samples:", "",
                    "| scenario | degraded | " + " | ".join(r["modalities"]) + " |", "|---|---|" + "---|" * len(r["modalities"])]
            if r.get("modality_weights"):
                out.append("| clean | — | " + " | ".join(f"{w:.3f}" for w in r["modality_weights"]["mean"]) + " |")
            for s in r["scenarios"]:
                if s.get("modality_weights"):
                    out.append(f"| {s['scenario']} | {subset_name(s)} | " + " | ".join(f"{w:.3f}" for w in s["modality_weights"]) + " |")
            out.append("")
    # Augmentation: the leading modality degraded in 33 % of the training samples.
    out += [f"### Leading-modality augmentation ({lead} noised or zeroed in 33 % of training samples): accuracy with {lead} degraded", "",
            "| method | training | clean | " + " | ".join(SCEN) + " | all modalities 0 |", "|---|---|---|" + "---|" * (len(SCEN) + 1)]
    for m in METHODS:
        base = f"robustness-fusion-{key}-{m}" if key != "bigs" else f"robustness-fusion-bigs-{m}-s1"
        for tag, folder in (("plain", base), ("augmented", base + "-aug")):
            r = load(folder, "report.json")
            if not r:
                continue
            row = {s["scenario"]: s["accuracy"] for s in r["scenarios"] if s["modalities"] == [lead]}
            allz = [s["accuracy"] for s in r["scenarios"] if s["scenario"] == "0" and len(s["modalities"]) == len(r["modalities"])]
            out.append(f"| fusion-{m} | {tag} | {r['clean_accuracy']:.4f} | " + " | ".join(f"{row.get(sc, float('nan')):.4f}" for sc in SCEN) +
                       (f" | {allz[0]:.4f} |" if allz else " | — |"))
    out.append("")

open(os.path.join(R, "fusion.md"), "w").write("\n".join(out) + "\n")
print("wrote", os.path.join(R, "fusion.md"))
