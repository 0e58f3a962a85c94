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
       "`docs/results/regenerate.sh [vulpi|small|bench|demo|sim|classic|robust|regress|stiffness|cluster|fusion|fast]` reruns them and "
       "`python3 docs/results/summarise.py` rewrites this page.", ""]

demo = load("demo/report.json")
out += ["## The main job: `touchstone demo` (simulated terrain, HAPTR2-Light)", "",
        "```", "touchstone demo --out runs/demo", "```", ""]
if demo:
    t = demo["training"]
    sim = demo["simulation"]
    out += [f"4000 MuJoCo foot steps on 8 terrains ({sim['seconds']:.1f} s on {sim['threads']} threads, "
            f"{sim['episodes_per_s']:.0f} episodes/s, {sim['redrawn']} diverged draws re-drawn); HAPTR2-Light trained "
            f"{t['epochs_run']} epochs (best {t['best_epoch']}) in {t['train_s']:.0f} s; whole run {demo['total_s']:.0f} s.", "",
            f"**Held-out test accuracy {demo['accuracy']:.4f}, Acc_min {demo['acc_min']:.4f} ({demo['acc_min_class']})**, "
            f"macro-F1 {demo['macro_f1']:.4f}, {demo['n_samples']} test steps, {demo['params']} parameters, "
            f"latency median {demo['latency_us']['median']:.0f} µs.", "",
            "| class | accuracy | F1 |", "|---|---|---|"]
    for c in demo["per_class"]:
        out.append(f"| {c['class']} | {c['accuracy']:.3f} | {c['f1']:.3f} |")
    mods = []
    for p in demo["noise_sweep"]:
        if p["modality"] not in mods:
            mods.append(p["modality"])
    levels = sorted({p["level"] for p in demo["noise_sweep"]})
    out += ["", "Accuracy with Gaussian noise (SD in standardised units) added to one modality's test signals:", "",
            "| noise SD | " + " | ".join(f"on {m}" for m in mods) + " |", "|---|" + "---|" * len(mods)]
    for l in levels:
        cells = [next(f"{p['accuracy']:.3f}" for p in demo["noise_sweep"] if p["modality"] == m and p["level"] == l) for m in mods]
        out.append(f"| {l} | " + " | ".join(cells) + " |")
    out += ["", "Details: [report](demo/report.md), ![confusion](demo/confusion.png) ![noise](demo/noise.png)", ""]
else:
    out += ["(not yet generated)", ""]

sim_rows = []
for s in ["box", "ball", "cylinder"]:
    f = R / "simulation" / f"gripper-{s}.txt"
    if f.exists():
        line = next((l for l in f.read_text().splitlines() if l.startswith("simulate gripper:")), "")
        sim_rows.append(f"| {s} | {line.replace('simulate gripper: ', '')} |")
if sim_rows:
    out += ["## MuJoCo soft-gripper episodes (5000 per shape)", "",
            "```", "touchstone simulate gripper --shapes SHAPE --episodes 5000 --seed 1 --out runs/sim_SHAPE", "```", "",
            "| shape | run |", "|---|---|"] + sim_rows + ["",
            "Box ran alone on the machine (the issue's floor: 5000 box episodes in under 10 minutes); ball and "
            "cylinder shared the 2 cores with a test build, so their wall times are upper bounds.", "",
            "Each file in [simulation/](simulation/) holds the hold-phase k-bin table (mean |a| and |ω| per 1/10 of the "
            "k range) and `inspect`'s summary of the written set (the loader rejects NaN/Inf, so a summary means none). "
            "Across the 10 bins of one uniform-k set, mean |a| falls with k and mean |ω| rises with k; at the stiff end "
            "(signal ∝ 1/k) a neighbouring pair of bins can swap by less than the between-episode scatter. The test "
            "`hold_phase_motion_changes_monotonically_with_k_for_every_shape` pairs the bins (same draws of every other "
            "parameter) and finds both strictly monotonic for every shape.", ""]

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
    old = load("vulpi-haptr2-light-cv5-burn/report.json")
    if old:
        new_s = sum((f.get("training") or {}).get("train_s", 0) for f in cv["folds"])
        old_s = sum((f.get("training") or {}).get("train_s", 0) for f in old["folds"])
        out += ["", f"Trained on the fast engine (the default): **{new_s:.0f} s of training for the 5 folds**. The same command on burn (`--engine burn`, an earlier run, "
                f"[vulpi-haptr2-light-cv5-burn](vulpi-haptr2-light-cv5-burn/report.md)): "
                f"{100*old['mean_accuracy']:.2f} ± {100*old['sd_accuracy']:.2f} %, Acc_min {100*old['mean_acc_min']:.2f} %, "
                f"{old_s:.0f} s of training ({old_s/new_s:.1f}× longer). The two engines draw different dropout masks, "
                "so their folds differ within the seed-to-seed spread."]
    out += ["", "Fold 2 of the fast run shared the cores with a build for a minute, so its `train s` is wall "
            "time under that load; `bench` below was measured alone.", "",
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

fast_models = ["haptr-light", "haptr2-light", "haptr-base", "haptr2-base", "haptr-large", "haptr2-large", "tcn-light", "tcn-base", "tcn-large",
               "cnn-rnn", "cnn", "cnn-lstm", "cnn-bilstm", "fusion-late", "fusion-moe", "fusion-mid", "fusion-lmf"]
fast = [(m, load(f"bench-fast-{m}-160x6.json")) for m in fast_models]
if any(b for _, b in fast):
    out += ["## Fast CPU inference beside burn's forward pass (160 × 6, 8 classes, one thread)", "",
            "```", "docs/results/regenerate.sh fast   # touchstone bench --model MODEL --shape 160x6 --classes 8 --calls N --json docs/results/bench-fast-MODEL-160x6.json", "```", "",
            "Both paths measured in the same run: single-sample latency (input prepared in advance, probabilities out) and batch-256 "
            "throughput. Floors (HAPTR2-Light): median ≤ 100 µs, p99 ≤ 200 µs, throughput ≥ 10× burn. PyTorch on this machine "
            "(../shared/notes/python-baselines.md): HAPTR-Light 0.62 ms, HAPTR2-Light 1.06 ms; the thesis's laptop 1.38 ms. "
            "The convolutional nets are compute-bound either way (CNN: ~12 M multiply-adds per sample), so burn's batched GEMM "
            "keeps up with ours in throughput while the fast path wins on single-sample latency. This is a shared VM: on 2026-12-15 "
            "repeated runs put HAPTR2-Light's median between 85 and 117 µs, burn's moving by the same factor (1.21–1.48 ms) — "
            "the ratio stays 13–14×; this table is one run of the command.", "",
            "| model | fast median / p99 µs | burn median / p99 µs | latency ratio | fast batch-256 samples/s | burn samples/s | throughput ratio | kernels |",
            "|---|---|---|---|---|---|---|---|"]
    for m, b in fast:
        if b:
            out.append(f"| {m} | {b['latency_us']['median']:.1f} / {b['latency_us']['p99']:.1f} | {b['burn']['latency_us']['median']:.0f} / {b['burn']['latency_us']['p99']:.0f} | "
                       f"{b['latency_ratio']:.1f}× | {b['throughput_per_s']:.0f} | {b['burn']['throughput_per_s']:.0f} | {b['throughput_ratio']:.1f}× | {b.get('instruction_set', '')} |")
    out.append("")

# aeon measured beside ours by aeon_bench.py (same data shape, one thread, same session).
ae = load("aeon-160x6.json") or {}
def aeon_ms(key):
    return f"aeon {ae[key]['median']/1e3:.1f} ms (median, measured beside ours)" if key in ae else "aeon not measured"
aeon = {"knn-dtw": aeon_ms("knn-dtw") + "; thesis 1,620 ms; floor 150 ms",
        "knn-dtw-band": aeon_ms("knn-dtw-band") + "; floor 20 ms",
        "1nn-dtw": "", "rocket": aeon_ms("rocket-transform").replace(" ms", " ms transform", 1) + "; thesis 180 ms; floor 10 ms",
        "rocket-per-channel": "floor 40 ms", "minirocket": ""}
rows = []
for m in ["knn-dtw", "knn-dtw-band", "1nn-dtw", "rocket", "rocket-per-channel", "minirocket"]:
    b = load(f"bench-{m}-160x6.json")
    if b:
        rows.append(f"| {m} | {b['latency_us']['median']/1e3:.1f} / {b['latency_us']['p99']/1e3:.1f} | {b['fit_s']:.1f} | {b['params']} | {aeon[m]} |")
if rows:
    out += ["## Classical baselines: single-query latency on the PUTany shape", "",
            "3443 random training series of 160 x 6 (8 classes), one query at a time, one thread; latency includes the "
            "classifier (ridge / neighbour vote). `knn-dtw` is k = 3 with the full window (the thesis), `knn-dtw-band` "
            "k = 3 within a 10 % Sakoe-Chiba band, `1nn-dtw` k = 1, full window.", "",
            "```", "touchstone bench --model METHOD --shape 160x6 --classes 8 --train 3443 --json docs/results/bench-METHOD-160x6.json", "```", "",
            "| method | latency median / p99 ms | fit s | params | reference |",
            "|---|---|---|---|---|"] + rows + ["",
            "Random series defeat the lower bounds (every candidate is about equally far), so the DTW figures are the "
            "worst case: the pruning only pays on real data (on the simulated terrain set below, `knn-dtw-band` answers in "
            "9.5 ms, measured under load). Ours and aeon's figures were taken in the same session, each on one core while a `compare` run "
            "used the other core. aeon: `NUMBA_NUM_THREADS=1 python docs/results/aeon_bench.py` (aeon 1.6.0, "
            f"numpy {ae.get('numpy', '?')}), numba compiled before timing.", ""]

for tag, title, cmd in [
    ("compare-basicmotions", "Method comparison on BasicMotions (own train/test split)",
     'touchstone compare --data "ts:../shared/data/BasicMotions?modalities=acc:0-2,gyro:3-5" --methods haptr-light,haptr2-light,rocket,rocket-per-channel,minirocket,knn-dtw,1nn-dtw --raw --out runs/compare-bm'),
    ("compare-simterrain", "Method comparison on the simulated terrain set (the demo's data and 20 % hold-out, seed 1)",
     "touchstone compare --data npz:runs/demo/data --methods rocket,minirocket,knn-dtw-band,knn-dtw,1nn-dtw --seed 1 --out runs/compare-simterrain"),
    ("compare-vulpi", "Method comparison on Vulpi (grouped 5-fold CV, the folds of the HAPTR2-Light CV above)",
     "touchstone compare --data vulpi:../shared/data/vulpi_terrain --methods rocket,minirocket,rocket-per-channel,1nn-dtw,knn-dtw,knn-dtw-band,tcn-light,tcn-base --folds 5 --out runs/compare-vulpi\n"
     "touchstone compare --data vulpi:../shared/data/vulpi_terrain --methods haptr-light --folds 5 --out runs/compare-vulpi-haptr"),
    ("compare-simterrain-raw", "The same, classical methods on raw inputs (run before per-channel standardisation became the default)",
     "touchstone compare --data npz:runs/demo/data --methods rocket,minirocket,knn-dtw-band,knn-dtw,1nn-dtw --seed 1 --raw --out runs/compare-simterrain-raw"),
    ("compare-simterrain-deep", "TCN and CNN-RNN on the same simulated terrain split (seed 1)",
     "touchstone compare --data npz:runs/demo/data --methods tcn-light,tcn-base,cnn-rnn --seed 1 --out runs/compare-simterrain-deep"),
]:
    r = load(f"{tag}/report.json")
    if not r:
        continue
    inputs = r.get("classical_inputs", "raw")
    out += [f"## {title}", "", "```", cmd, "```", "",
            f"Classical methods on {inputs} inputs" + (" (per channel, training-split statistics, as the deep models)." if inputs == "standardised" else " (as the published figures)."), "",
            "| method | accuracy | Acc_min (class) | params | latency median / p99 µs | train s |", "|---|---|---|---|---|---|"]
    for m in r["methods"]:
        sd = f" ± {m['accuracy_sd']:.4f}" if len(m.get("folds", [])) > 1 else ""
        out.append(f"| {m['name']} | {m['accuracy']:.4f}{sd} | {m['acc_min']:.4f} ({m['acc_min_class']}) | {m['params']} | "
                   f"{m['latency_us']['median']:.0f} / {m['latency_us']['p99']:.0f} | {m['train_s']:.1f} |")
    if tag == "compare-vulpi" and cv:
        out.append(f"| haptr2-light (the CV above, same folds) | {cv['mean_accuracy']:.4f} ± {cv['sd_accuracy']:.4f} | {cv['mean_acc_min']:.4f} (mean) | "
                   f"{cv['params']} | {cv['latency_us']['median']:.0f} / {cv['latency_us']['p99']:.0f} | "
                   f"{sum((f.get('training') or {}).get('train_s', 0) for f in cv['folds']) / len(cv['folds']):.1f} |")
    extra = load("compare-vulpi-haptr/report.json") if tag == "compare-vulpi" else None
    for m in (extra or {}).get("methods", []):
        out.append(f"| {m['name']} (`compare-vulpi-haptr`, same folds) | {m['accuracy']:.4f} ± {m['accuracy_sd']:.4f} | {m['acc_min']:.4f} ({m['acc_min_class']}) | "
                   f"{m['params']} | {m['latency_us']['median']:.0f} / {m['latency_us']['p99']:.0f} | {m['train_s']:.1f} |")
    if tag in ("compare-simterrain", "compare-simterrain-raw") and demo:
        out.append(f"| haptr2-light (from `touchstone demo`, same split) | {demo['accuracy']:.4f} | {demo['acc_min']:.4f} ({demo['acc_min_class']}) | "
                   f"{demo['params']} | {demo['latency_us']['median']:.0f} / {demo['latency_us']['p99']:.0f} | {demo['training']['train_s']:.1f} |")
    out += ["", f"Plots: ![accuracy vs latency]({tag}/accuracy_latency.png) ![accuracy vs parameters]({tag}/accuracy_params.png)", ""]


st = [(m, load(f"stiffness-box1200-{m}/report.json")) for m in ["cnn", "cnn-lstm"]]
st = [(m, r) for m, r in st if r]
if st:
    out += ["## Stiffness k from simulated squeezes (1200 box episodes, held-out 20 %)", "",
            "```", "touchstone simulate gripper --shapes box --episodes 1200 --seed 5 --out runs/grip1200",
            "touchstone train --data npz:runs/grip1200 --model MODEL --epochs 60 --out runs/grip1200-MODEL", "```", "",
            "| model | MAE N/m | MAPE % | RMSE N/m | params | latency median µs | train s |", "|---|---|---|---|---|---|---|"]
    for m, r in st:
        out.append(f"| {m} | {r['mae']:.1f} | {r['mape']:.2f} | {r['rmse']:.1f} | {r['params']} | {r['latency_us']['median']:.0f} | {r['training']['train_s']:.0f} |")
    out += ["", "k is drawn U(300, 1400) N/m. The thesis (its own simulator, 5000 episodes, 5-fold CV): CNN 15.7 N/m / 2.0 %, "
            "CNN-LSTM 6.8 / 0.9 %, CNN-BiLSTM 6.5 / 0.9 %: the same ranking (the recurrent block halves the error). The "
            "5-fold CV on 5000 episodes is not run yet (about 5 h of one core for the three models). Trained while other "
            "jobs shared the 2 cores. The CNN-LSTM row was retrained on 2026-12-24 after its forget-gate bias started at 1 "
            "(before: MAE 37.4, MAPE 4.55 %, RMSE 47.8, best epoch 43 of 58; now best epoch 47 of 60: the same error "
            "after 60 epochs, and no ten-epoch plateau at the start).", ""]

scv = [(m, load(f"stiffness-cv5-{m}/report.json")) for m in ["cnn", "cnn-lstm", "cnn-bilstm"]]
scv = [(m, r) for m, r in scv if r]
if scv:
    out += ["## Stiffness: 5-fold CV on 5000 simulated box squeezes (30 epochs)", "",
            "```", "docs/results/regenerate.sh stiffness   # simulate gripper --episodes 5000 --seed 21; cv --model MODEL --folds 5 --epochs 30", "```", "",
            "| model | MAE N/m (mean ± SD) | MAPE % (mean ± SD) | RMSE N/m | params | thesis MAE / MAPE |", "|---|---|---|---|---|---|"]
    thesis = {"cnn": "15.7 / 2.0 %", "cnn-lstm": "6.8 / 0.9 %", "cnn-bilstm": "6.5 / 0.9 %"}
    for m, r in scv:
        out.append(f"| {m} | {r['mean_mae']:.1f} ± {r['sd_mae']:.1f} | {r['mean_mape']:.2f} ± {r['sd_mape']:.2f} | {r['mean_rmse']:.1f} | {r['params']} | {thesis[m]} |")
    out += ["", "The thesis's protocol (5000 episodes, 5 folds of 1000 held-out squeezes) on our own simulator, 30 epochs per fold, "
            "trained while other jobs shared the 2 cores. Per-fold tables: `stiffness-cv5-MODEL/report.md`.", ""]
sh = load("stiffness-shapes/report.json")
if sh:
    out += ["## Stiffness: shape generalisation (thesis table 5.2)", "",
            "CNN-LSTM trained on 2100 episodes of all three shapes (`simulate gripper --shapes box,ball,cylinder --episodes 2100 --seed 22`), "
            "30 epochs, scored on the held-out 20 % per shape:", "",
            "| shape | MAE N/m | MAPE % | RMSE N/m | test episodes |", "|---|---|---|---|---|"]
    for g in sh.get("per_group", []):
        out.append(f"| {g['group']} | {g['mae']:.1f} | {g['mape']:.2f} | {g['rmse']:.1f} | {g['n_samples']} |")
    out.append(f"| all | {sh['mae']:.1f} | {sh['mape']:.2f} | {sh['rmse']:.1f} | {sh['n_samples']} |")
    out.append("")
s2r = load("stiffness-sim2real/report.json")
if s2r:
    out += ["## Stiffness: sim-to-real (thesis table 5.3)", "",
            "CNN-LSTM trained on the 2000 simulated box episodes plus N episodes of a second simulated domain with shifted "
            "physics (`simulate gripper --domain shifted`: fingers 25 % stiffer, noisier and biased IMUs, a 0.8 ms step; "
            f"500 episodes, seed 23), tested on the same {s2r['real_test_samples']} shifted-domain episodes for every N:", "",
            "| N | MAE N/m | MAPE % | RMSE N/m |", "|---|---|---|---|"]
    for c in s2r["curve"]:
        out.append(f"| {c['n']} | {c['mae']:.1f} | {c['mape']:.2f} | {c['rmse']:.1f} |")
    out += ["", "![MAE against N](stiffness-sim2real/curve.png)", ""]

cov = [(m, load(f"covid3month-{m}/report.json")) for m in ["cnn", "cnn-lstm", "cnn-bilstm"]]
cov = [(m, r) for m, r in cov if r]
if cov:
    out += ["## Regression on Covid3Month (own split: 140 train / 61 test)", "",
            "```", "touchstone train --data ts:../shared/data/Covid3Month --model MODEL --out runs/covid-MODEL", "```", "",
            "| model | test RMSE | MAE | params | best epoch / run |", "|---|---|---|---|---|"]
    for m, r in cov:
        t = r.get("training") or {}
        out.append(f"| {m} | {r['rmse']:.4f} | {r['mae']:.4f} | {r['params']} | {t.get('best_epoch')} / {t.get('epochs_run')} |")
    out += ["", "Published test RMSE (../shared/data/README.md): ROCKET 0.0389, 1NN-DTW 0.0522, 1NN-ED 0.0531, "
            "InceptionTime 0.0556; predicting the training mean gives 0.0447. The thesis's regressors (about 0.9 M "
            "parameters) overfit 119 training series from the second epoch on: the kept model is the first epoch's, "
            "which predicts almost the mean. They are built for thousands of gripper episodes; on this set they "
            "are no better than the mean (lower learning rates, 3e-4 and 1e-4, gave the same).", ""]

cc = load("compare-covid3month/report.json")
if cc:
    out += ["### All regression methods on Covid3Month, one `compare` run", "",
            "```", "touchstone compare --data ts:../shared/data/Covid3Month --methods rocket,minirocket,knn-dtw,1nn-dtw,cnn,cnn-lstm,cnn-bilstm --raw --seed 0 --out runs/compare-covid", "```", "",
            "| method | test RMSE | MAE | params | latency median µs | train s |", "|---|---|---|---|---|---|"]
    for m in cc["methods"]:
        out.append(f"| {m['name']} | {m['rmse']:.4f} | {m['mae']:.4f} | {m['params']} | {m['latency_us']['median']:.0f} | {m['train_s']:.1f} |")
    out += ["", "ROCKET is ridge regression (`RidgeCV` α grid) on the 20,000 ROCKET features, KNN-DTW the mean "
            "target of the neighbours. A test checks ROCKET (mean of 3 seeds, 0.0413) and 1-NN DTW (0.0541) against "
            "the published 0.0389 / 0.0522 within 0.004. Measured while other jobs shared the 2 cores (p99 latencies are inflated).", ""]

# ---- Robustness (issue 5) ----
def rob(tag):
    return load(f"robustness-{tag}/report.json")


def curve(r, kind, mods):
    for c in r["sweeps"]:
        if c["kind"] == kind and c["modalities"] == mods:
            return c["points"]
    return None


def scen(r, code, mods):
    for x in r["scenarios"]:
        if x["scenario"] == code and x["modalities"] == mods:
            return x["accuracy"]
    return None


for ds_tag, ds_title, models in [
    ("sim", "simulated terrain (the demo's data and split, seed 1)", ["haptr2-light", "haptr-light", "haptr2-light-aug"]),
    ("vulpi", "Vulpi (grouped 20 % hold-out)", ["haptr2-light", "haptr-light"]),
]:
    reps = {m: rob(f"{ds_tag}-{m}") for m in models}
    reps = {m: r for m, r in reps.items() if r}
    if not reps:
        continue
    base = next(iter(reps.values()))
    mods = base["modalities"]
    targets = [[m] for m in mods] + ([mods] if len(mods) > 1 else [])
    out += [f"## Robustness on {ds_title}", "",
            "```", "docs/results/regenerate.sh robust   # the exact commands are in that block", "```", "",
            "Clean held-out accuracy: " + ", ".join(f"{m} {r['clean_accuracy']:.4f}" for m, r in reps.items()) + ".", ""]
    for kind, label in [("uniform", "Uniform noise U(−a, a) added to one modality (thesis fig. 6.6)"), ("gaussian", "Gaussian noise N(0, σ) added")]:
        cols = [(m, t) for t in targets for m in reps if curve(reps[m], kind, t)]
        if not cols:
            continue
        out += [f"### {label}: accuracy", "",
                "| level | " + " | ".join(f"{m} on {'+'.join(t)}" for m, t in cols) + " |", "|---|" + "---|" * len(cols)]
        levels = [p["level"] for p in curve(reps[cols[0][0]], kind, cols[0][1])]
        for i, l in enumerate(levels):
            out.append(f"| {l:.3f} | " + " | ".join(f"{curve(reps[m], kind, t)[i]['accuracy']:.4f}" for m, t in cols) + " |")
        out.append("")
        if "haptr2-light" in reps and "haptr-light" in reps:
            diffs, vals = [], []
            for t in targets:
                a, b = curve(reps["haptr2-light"], kind, t), curve(reps["haptr-light"], kind, t)
                if a and b:
                    d = 100 * (a[-1]['accuracy'] - b[-1]['accuracy'])
                    drop_a, drop_b = 100 * (a[0]['accuracy'] - a[-1]['accuracy']), 100 * (b[0]['accuracy'] - b[-1]['accuracy'])
                    vals.append(d)
                    diffs.append(f"on {'+'.join(t)} {d:+.1f} points (drops from clean: {drop_a:.1f} vs {drop_b:.1f})")
            verdict = ("**the MAL does not help here**" if all(v < 0 for v in vals) else
                       "**the MAL helps here**" if all(v > 0 for v in vals) else "the MAL's effect is mixed here")
            out += [f"HAPTR2-Light (MAL) minus HAPTR-Light at the highest level ({levels[-1]:g}): " + ", ".join(diffs) +
                    f": {verdict} (the thesis: about +10 points at its highest noise).", ""]
    pay = {m: r["payload"] for m, r in reps.items() if r.get("payload")}
    if pay:
        first = next(iter(pay.values()))
        out += [f"### Payload change (bias on {', '.join(first['force_channels'])} along gravity, leg {first['swing_deg'][0]:g}° → "
                f"{first['swing_deg'][1]:g}° from the normal; 0 = original mass, 2 = three times; thesis fig. 6.5)", "",
                "| extra mass | " + " | ".join(pay) + " |", "|---|" + "---|" * len(pay)]
        for i, p in enumerate(first["points"]):
            out.append(f"| {p['level']:.1f} | " + " | ".join(f"{pay[m]['points'][i]['accuracy']:.4f}" for m in pay) + " |")
        out.append("")
    out += ["### Accuracy under each degradation, per degraded modality subset (thesis figs. 7.1-7.3)", ""]
    for m, r in reps.items():
        subsets = []
        for x in r["scenarios"]:
            if x["modalities"] not in subsets:
                subsets.append(x["modalities"])
        codes = []
        for x in r["scenarios"]:
            if x["scenario"] not in codes:
                codes.append(x["scenario"])
        out += [f"**{m}** (clean {r['clean_accuracy']:.4f}):", "",
                "| degradation | " + " | ".join("+".join(t) for t in subsets) + " |", "|---|" + "---|" * len(subsets)]
        for c in codes:
            out.append(f"| {c} | " + " | ".join(f"{scen(r, c, t):.4f}" for t in subsets) + " |")
        out += ["", f"![{m} heat map](robustness-{ds_tag}-{m}/heatmap.png)", ""]
        w = r.get("modality_weights")
        if w:
            out += [f"Modality attention (clean, mean over samples and steps): " + ", ".join(f"{n} {v:.3f}" for n, v in zip(w["modalities"], w["mean"])) +
                    f". ![weights per step](robustness-{ds_tag}-{m}/weights-per-step.png) ![per class](robustness-{ds_tag}-{m}/weights-per-class.png) "
                    f"![under degradation](robustness-{ds_tag}-{m}/weights-shift.png)", ""]

abl = load("ablation-sim/report.json")
if abl:
    out += ["## Single-modality ablation on the simulated terrain split (HAPTR-Light, the demo's budget)", "",
            "```", "touchstone ablation --data npz:runs/demo/data --model haptr-light --epochs 21 --batch-size 32 --patience 12 --seed 1 --out runs/sim-ablation", "```", "",
            "| trained on | accuracy | Acc_min (class) | params |", "|---|---|---|---|"]
    for row in abl["ablation"]:
        out.append(f"| {' + '.join(row['modalities'])} | {row['accuracy']:.4f} | {row['acc_min']:.4f} ({row['acc_min_class']}) | {row['params']} |")
    out += ["", f"Leading modality: **{abl['leading_modality']}** (thesis, PUTany: torques alone 88 %, forces alone 60 %).", ""]
    lead = abl["leading_modality"]
    rows = [(m, rob(f"sim-{m}")) for m in ["haptr2-light", "haptr-light", "haptr2-light-aug"]]
    rows = [(m, r) for m, r in rows if r]
    if rows:
        out += [f"## Degradation augmentation (thesis tables 7.4-7.6): clean, noised and zeroed {lead} at test time", "",
                f"`haptr2-light-aug` is HAPTR2-Light trained with `--augment degrade=0.33 --leading-modality {lead}`; "
                "the noise is N(0, 0.7), zeroing is a dead sensor.", "",
                f"| model | clean | N σ=0.7 on {lead} | 0 on {lead} | N σ=0.7 on all | 0 on all |", "|---|---|---|---|---|---|"]
        for m, r in rows:
            allm = r["modalities"]
            out.append(f"| {m} | {r['clean_accuracy']:.4f} | {scen(r, 'N', [lead]):.4f} | {scen(r, '0', [lead]):.4f} | "
                       f"{scen(r, 'N', allm):.4f} | {scen(r, '0', allm):.4f} |")
        out.append("")

cl = load("cluster-bigs/report.json")
if cl:
    out += ["## Unsupervised recognition on BiGS V2 (thesis figs. 5.2-5.3): 51 objects, all six files pooled", "",
            "```", "docs/results/regenerate.sh cluster   # cluster --data \"bigs2:../shared/data/bigs_v2?label=object&split=pooled\" --method all --clusters 51 --seeds 5 --dec-epochs 30", "```", "",
            f"{cl['n_fit']} static readings of 72 electrodes, standardised per electrode; mean ± SD over {cl['options']['seeds']} seeds. "
            "Silhouette in the space each method grouped in (DEC-latent: its 10-d latent space).", "",
            "| method | accuracy | NMI | purity | ARI | silhouette | s per run |", "|---|---|---|---|---|---|---|"]
    for m in cl["methods"]:
        out.append(f"| {m['name']} | {m['accuracy']:.3f} ± {m['sd_accuracy']:.3f} | {m['nmi']:.3f} ± {m['sd_nmi']:.3f} | "
                   f"{m['purity']:.3f} ± {m['sd_purity']:.3f} | {m['ari']:.3f} | {m['silhouette']:.3f} ({m['silhouette_space']}) | {m['seconds']:.0f} |")
    q = load("cluster-bigs-quantile/report.json")
    if q:
        out += ["", "The same with rank-scaled electrodes (`--scale quantile`, robust to the electrodes' heavy tails):", "",
                "| method | accuracy | NMI | purity | ARI |", "|---|---|---|---|---|"]
        for m in q["methods"]:
            out.append(f"| {m['name']} | {m['accuracy']:.3f} ± {m['sd_accuracy']:.3f} | {m['nmi']:.3f} | {m['purity']:.3f} | {m['ari']:.3f} |")
    v = load("cluster-bigs-svd10/report.json")
    if v:
        out += ["", f"The baselines on 10 truncated-SVD dimensions (`--svd 10`, {100 * v['svd_explained']:.1f} % of the squared norm), as the thesis runs them:", "",
                "| method | accuracy | NMI | purity | ARI |", "|---|---|---|---|---|"]
        for m in v["methods"]:
            out.append(f"| {m['name']} | {m['accuracy']:.3f} ± {m['sd_accuracy']:.3f} | {m['nmi']:.3f} | {m['purity']:.3f} | {m['ari']:.3f} |")
    out += ["", "Thesis (DEC on autoencoder latents): accuracy 0.79, NMI 0.90, purity 0.80. Not reached here, by any method: "
            "see the note below the pictures.", "",
            "![t-SNE of the inputs, true objects](cluster-bigs/tsne-input-labels.png)",
            "![t-SNE of DEC's latent space, true objects](cluster-bigs/tsne-latent-dec-latent-labels.png)", "",
            "How separable the 51 objects are at all (`python3 docs/results/bigs_separability.py`, scikit-learn on the same pooled readings): "
            "scikit-learn's k-means (51, 10 restarts) 0.14 / NMI 0.30, Ward 0.15, spectral (10-NN graph) 0.16 — the figures of our "
            "implementations above. Supervised, shuffled 5-fold: 1-NN 0.72, random forest 0.79 — but only because a test reading's "
            "neighbours are the same object's readings from the same orientation and session. Trained on two palm orientations and "
            "tested on the third, 1-NN scores 0.03–0.04 and a random forest 0.01–0.04 (chance 0.02): an object's readings at "
            "different orientations share nothing a classifier can use, so every object is at least three unrelated groups, and a "
            "one-to-one matching of 51 clusters to 51 objects cannot approach 0.79 on the pooled set.", ""]
palms = [(p_, load(f"cluster-bigs-palm-{p_}/report.json")) for p_ in ["down", "45", "side"]]
palms = [(p_, r) for p_, r in palms if r]
if palms:
    out += ["## BiGS V2 clustering, one palm orientation at a time", "",
            "```", "touchstone cluster --data \"bigs2:../shared/data/bigs_v2?label=object&split=pooled&palm=P\" --method all --clusters 51 --seeds 5 --dec-epochs 30 --out runs/cluster-bigs-P", "```", "",
            "Each orientation's train and test file (all 51 objects); accuracy / NMI, mean of 5 seeds:", "",
            "| method | " + " | ".join(f"palm {p_}" for p_, _ in palms) + " |", "|---|" + "---|" * len(palms)]
    for i, m in enumerate(palms[0][1]["methods"]):
        out.append(f"| {m['name']} | " + " | ".join(f"{r['methods'][i]['accuracy']:.3f} / {r['methods'][i]['nmi']:.3f}" for _, r in palms) + " |")
    out.append("")
sil = load("silhouette-bigs/report.json")
if sil:
    out += ["## Silhouette analysis on BiGS V2 (thesis table 5.4)", "",
            "```", "touchstone silhouette --data \"bigs2:../shared/data/bigs_v2?label=object&split=pooled\" --method dec-latent --clusters 2..7 --dec-epochs 30 --out runs/silhouette-bigs", "```", "",
            f"Mean silhouette of DEC-latent in its {sil['silhouette_space']} space, one seed:", "",
            "| clusters | silhouette | accuracy | NMI |", "|---|---|---|---|"]
    for r in sil["rows"]:
        out.append(f"| {r['clusters']} | {r['silhouette']:.4f} | {r['accuracy']:.4f} | {r['nmi']:.4f} |")
    best = max(sil["rows"], key=lambda r: r["silhouette"])
    out += ["", f"![silhouette against the number of clusters](silhouette-bigs/silhouette.png)",
            f"![per-sample silhouettes, {best['clusters']} clusters](silhouette-bigs/silhouette-k{best['clusters']}.png)", ""]
ucr = [(s_, load(f"cluster-ucr-{s_}/report.json")) for s_ in ["ArrowHead", "GunPoint", "ItalyPowerDemand", "OSULeaf"]]
ucr = [(s_, r) for s_, r in ucr if r]
if ucr:
    import csv
    pub = {}
    for kind in ["clacc", "nmi"]:
        f = R.parent.parent.parent / "shared/data/published_results/distance_based_clustering_2023" / f"TEST_{kind}_normalised.csv"
        if f.exists():
            rows = list(csv.reader(f.open()))
            col = rows[0].index("ed")
            pub[kind] = {r[0]: float(r[col]) for r in rows[1:]}
    out += ["## k-means (Euclidean) on UCR sets: fitted on train, scored on test", "",
            "```", "touchstone cluster --data ts:../shared/data/SET --method kmeans --scale series --seeds 5 --out runs/cluster-SET", "```", "",
            "Series z-normalised; k = number of classes; test series take the nearest centroid; mean of 5 seeds. Published: "
            "Holder, Middlehurst & Bagnall 2023, k-means with Euclidean distance (`ed`), normalised.", "",
            "| set | accuracy | published | NMI | published |", "|---|---|---|---|---|"]
    for s_, r in ucr:
        m = r["methods"][0]
        pa = pub.get("clacc", {}).get(s_)
        pn = pub.get("nmi", {}).get(s_)
        out.append(f"| {s_} | {m['accuracy']:.4f} | {pa:.4f} | {m['nmi']:.4f} | {pn:.4f} |" if pa is not None and pn is not None else f"| {s_} | {m['accuracy']:.4f} | - | {m['nmi']:.4f} | - |")
    out.append("")

# ---- Terrain (issue 22): terrain_table.py writes terrain.md; its first table here ----
terrain = R / "terrain.md"
if terrain.exists():
    lines = terrain.read_text().splitlines()
    heads = [i for i, l in enumerate(lines) if l.startswith("## ")]
    first = next(i for i, l in enumerate(lines) if l.startswith("| method"))
    end = heads[0] if heads else len(lines)
    out += ["## Wheeled-robot terrain: every method on the published protocol", "",
            "```", "docs/results/regenerate.sh terrain-best   # HAPTR2-Light on the spectrogram, 5-fold grouped CV",
            "docs/results/regenerate.sh terrain        # the other rows, seeds, best vs last epoch", "```", "",
            "Seeds, the epoch choice fold by fold and streaming latency: [terrain.md](terrain.md).", ""]
    out += lines[first:end]
    out.append("")

# ---- Multi-modal fusion (issue 8): fusion_tables.py writes fusion.md; its headline tables here ----
fusion = R / "fusion.md"
if fusion.exists():
    lines = fusion.read_text().splitlines()
    heads = [i for i, l in enumerate(lines) if l.startswith("## ")]
    cut = heads[2] if len(heads) > 2 else len(lines)
    out += ["## Multi-modal fusion (Late, MoE, Mid, LMF)", "",
            "```", "docs/results/regenerate.sh fusion   # cv / train / ablation / robustness with --model fusion-late|moe|mid|lmf", "```", "",
            "Heat maps, augmentation tables and MoE gate weights per degradation: [fusion.md](fusion.md).", ""]
    out += [("#" + l if l.startswith("## ") else l) for l in lines[heads[0]:cut]]
    out.append("")

# Hand-written sections at the end (from `## ROS 2 bags` on) are kept as they are.
previous = (R / "README.md").read_text() if (R / "README.md").exists() else ""
tail = previous[previous.find("## ROS 2 bags"):] if "## ROS 2 bags" in previous else ""
(R / "README.md").write_text("\n".join(out) + "\n" + tail)
print("wrote", R / "README.md")
