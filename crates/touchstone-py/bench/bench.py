"""Per-call cost of the fast path from Python, beside the same path timed in Rust, and the
package's import time. Writes JSON and Markdown (docs/results/python/ by default).

    python crates/touchstone-py/bench/bench.py [--out docs/results/python] [--calls 5000]

A HAPTR2-Light is fitted for 2 epochs on random 160 x 6 cases (timing needs weights, not
accuracy); `predict_proba` on one (1, 6, 160) float32 case is timed call by call with
`perf_counter_ns`, and `TrainedModel.latency_us` times the same model's fast path inside Rust
(the figure the CLI's reports give) and `predict_proba` of the same case timed inside Rust (the
call Python makes, without the binding). Medians over `--calls` calls after 10 % warm-up.
"""
import argparse
import json
import os
import pathlib
import platform
import statistics
import subprocess
import sys
import time


def import_seconds(stmt, repeats=5):
    """Median wall time of a fresh interpreter running `stmt`, minus an empty interpreter's."""
    def run(code):
        t = time.perf_counter()
        subprocess.run([sys.executable, "-c", code], check=True)
        return time.perf_counter() - t

    base = statistics.median(run("pass") for _ in range(repeats))
    return statistics.median(run(stmt) for _ in range(repeats)) - base


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default="docs/results/python")
    ap.add_argument("--calls", type=int, default=5000)
    a = ap.parse_args()
    import numpy as np

    import touchstone as ts

    rng = np.random.default_rng(0)
    X = rng.standard_normal((64, 6, 160)).astype(np.float32)
    y = np.repeat(np.arange(4), 16)
    clf = ts.HaptrClassifier(modalities="force:0-2,torque:3-5", epochs=2, random_state=0).fit(X, y)
    model = clf.model_
    one = np.ascontiguousarray(X[:1])
    warm = max(a.calls // 10, 1)
    calls = [("TrainedModel.predict_proba", lambda: model.predict_proba(one)), ("HaptrClassifier.predict_proba", lambda: clf.predict_proba(one))]
    # Three rounds, each timing the Rust baselines and the Python calls back to back; medians of
    # the rounds (the machine's other load moves all of them together).
    rounds = []
    for _ in range(3):
        r = {"rust": model.native.predict_proba_latency_us(one, a.calls), "rust_network": model.latency_us(a.calls)}
        for name, call in calls:
            for _ in range(warm):
                call()
            ns = []
            for _ in range(a.calls):
                t = time.perf_counter_ns()
                call()
                ns.append(time.perf_counter_ns() - t)
            r[name] = statistics.median(ns) / 1000
        rounds.append(r)
    med = {k: statistics.median(r[k] for r in rounds) for k in rounds[0]}
    rust, rust_report = med.pop("rust"), med.pop("rust_network")
    rows = med
    result = {
        "model": "haptr2-light",
        "shape": "1x6x160",
        "calls": a.calls,
        "rust_predict_proba_median_us": rust,
        "rust_fast_path_network_median_us": rust_report,
        "python_median_us": rows,
        "python_overhead_us": {k: v - rust for k, v in rows.items()},
        "import_s": {"import touchstone": import_seconds("import touchstone"), "import touchstone + estimators (scikit-learn)": import_seconds("import touchstone; touchstone.HaptrClassifier")},
        "python": platform.python_version(),
        "numpy": np.__version__,
        "cpu_threads_allowed": os.environ.get("RAYON_NUM_THREADS", "all"),
    }
    out = pathlib.Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "bench.json").write_text(json.dumps(result, indent=2) + "\n")
    md = [
        "# Python package: per-call overhead and import time",
        "",
        "Regenerate: `python crates/touchstone-py/bench/bench.py --out docs/results/python` (from the repo root, in a venv with the package installed).",
        "",
        f"HAPTR2-Light, one {result['shape']} float32 case, median of {a.calls} calls after warm-up; Python {result['python']}, numpy {result['numpy']}.",
        "",
        "Timings move with the machine's load (the fast path is ~100 µs on an idle AVX-512 core, several times that on a loaded",
        "AVX2 one); the Rust and Python figures are taken back to back in one process, three rounds, so their difference is the",
        "binding's cost.",
        "",
        "| call | median µs | over the same call in Rust |",
        "|---|---|---|",
        f"| Rust: the network alone on prepared inputs (the reports' latency) | {rust_report:.1f} | — |",
        f"| Rust: `TrainedModel::predict_proba` on the case (standardise, pad, forward, softmax), timed in Rust | {rust:.1f} | — |",
    ]
    md += [f"| `{k}` | {v:.1f} | +{v - rust:.1f} µs |" for k, v in rows.items()]
    md += ["", "| import | seconds |", "|---|---|"] + [f"| `{k}` | {v:.3f} |" for k, v in result["import_s"].items()]
    (out / "bench.md").write_text("\n".join(md) + "\n")
    print("\n".join(md))


if __name__ == "__main__":
    main()
