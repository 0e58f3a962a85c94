"""Summarises `touchstone ros2` latency runs (docs/results/regenerate.sh ros2) into
report.json, report.md and latency.svg: end-to-end latency from a window's last clock message
arriving at the node to its prediction arriving at `ros2 echo` (echo_received_ns - received_ns),
and the node's own share (published_ns - received_ns), median and p99, plus messages dropped and
the sustained windows per second.

usage: ros2_latency.py OUT_DIR CPU LABEL:RUN_DIR [LABEL:RUN_DIR ...]
(each RUN_DIR holds echo.jsonl, node.json and play.json)
"""
import json
import sys
from pathlib import Path


def quantile(xs, q):
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(q * (len(xs) - 1) + 0.5))]


def summarise(label, run):
    lines = [json.loads(l) for l in (run / "echo.jsonl").read_text().splitlines()]
    node = json.loads((run / "node.json").read_text())
    play = json.loads((run / "play.json").read_text())
    e2e = [(p["echo_received_ns"] - p["received_ns"]) / 1e6 for p in lines]
    own = [(p["published_ns"] - p["received_ns"]) / 1e6 for p in lines]
    span_s = (max(p["echo_received_ns"] for p in lines) - min(p["echo_received_ns"] for p in lines)) / 1e9
    received = {t: c["received"] for t, c in node["topics"].items()}
    return {
        "run": label,
        "windows": len(lines),
        "latency_median_ms": quantile(e2e, 0.5),
        "latency_p99_ms": quantile(e2e, 0.99),
        "latency_max_ms": max(e2e),
        "node_median_ms": quantile(own, 0.5),
        "node_p99_ms": quantile(own, 0.99),
        "classify_median_us": quantile([p["latency_us"] for p in lines], 0.5),
        "windows_per_s": len(lines) / span_s if span_s > 0 else None,
        "published": play["published"],
        "received": received,
        "dropped": {t: c["dropped"] for t, c in node["topics"].items()},
        "play_seconds": play["seconds"],
        "e2e_ms": sorted(e2e),
    }


def svg(rows, path):
    """The latency CDF of each run (log-scaled ms), as SVG: no plotting library needed."""
    import math

    w, h, left, bottom = 640, 360, 60, 40
    lo, hi = 0.1, max(max(r["e2e_ms"]) for r in rows) * 1.2
    x = lambda ms: left + (math.log10(max(ms, lo)) - math.log10(lo)) / (math.log10(hi) - math.log10(lo)) * (w - left - 20)
    y = lambda f: h - bottom - f * (h - bottom - 20)
    colours = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd"]
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" font-family="sans-serif" font-size="12">',
           f'<rect width="{w}" height="{h}" fill="white"/>',
           f'<line x1="{left}" y1="{y(0)}" x2="{w - 20}" y2="{y(0)}" stroke="black"/>',
           f'<line x1="{left}" y1="{y(0)}" x2="{left}" y2="{y(1)}" stroke="black"/>',
           f'<text x="{w / 2}" y="{h - 8}" text-anchor="middle">end-to-end latency, ms (clock message at the node → prediction at echo)</text>',
           f'<text x="14" y="{h / 2}" transform="rotate(-90 14 {h / 2})" text-anchor="middle">fraction of windows</text>']
    for ms in [0.1, 0.3, 1, 3, 10, 30, 100]:
        if ms <= hi:
            out.append(f'<line x1="{x(ms):.1f}" y1="{y(0)}" x2="{x(ms):.1f}" y2="{y(0) + 4}" stroke="black"/><text x="{x(ms):.1f}" y="{y(0) + 16}" text-anchor="middle">{ms:g}</text>')
    for f in [0, 0.5, 0.99]:
        out.append(f'<text x="{left - 6}" y="{y(f) + 4:.1f}" text-anchor="end">{f:g}</text><line x1="{left}" y1="{y(f):.1f}" x2="{w - 20}" y2="{y(f):.1f}" stroke="#ddd"/>')
    for k, r in enumerate(rows):
        xs = r["e2e_ms"]
        pts = " ".join(f"{x(v):.1f},{y((i + 1) / len(xs)):.1f}" for i, v in enumerate(xs))
        c = colours[k % len(colours)]
        out.append(f'<polyline fill="none" stroke="{c}" stroke-width="2" points="{pts}"/>')
        out.append(f'<text x="{left + 10}" y="{30 + 16 * k}" fill="{c}">{r["run"]} (median {r["latency_median_ms"]:.2f} ms, p99 {r["latency_p99_ms"]:.2f} ms)</text>')
    out.append("</svg>")
    path.write_text("\n".join(out) + "\n")


def main():
    out, cpu = Path(sys.argv[1]), sys.argv[2]
    rows = [summarise(a.split(":", 1)[0], Path(a.split(":", 1)[1])) for a in sys.argv[3:]]
    out.mkdir(parents=True, exist_ok=True)
    svg(rows, out / "latency.svg")
    for r in rows:
        del r["e2e_ms"]
    (out / "report.json").write_text(json.dumps({"cpu": cpu, "runs": rows}, indent=2) + "\n")
    md = [f"# `touchstone ros2 node` latency ({cpu})", "",
          "| run | windows | e2e median ms | e2e p99 ms | node median ms | classify median µs | windows/s | dropped |",
          "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        wps = f"{r['windows_per_s']:.0f}" if r["windows_per_s"] else "–"
        md.append(f"| {r['run']} | {r['windows']} | {r['latency_median_ms']:.3f} | {r['latency_p99_ms']:.3f} | {r['node_median_ms']:.3f} | {r['classify_median_us']:.0f} | {wps} | {sum(r['dropped'].values())} |")
    md += ["", "![latency CDF](latency.svg)", ""]
    (out / "report.md").write_text("\n".join(md))


if __name__ == "__main__":
    main()
