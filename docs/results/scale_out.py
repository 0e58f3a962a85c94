"""Issue 36's worked sweep: the same grid (seeds × windows × front-end, HAPTR2-Light on the
wheeled-robot terrain set) run on every engine — in one process, as `--fold-tasks --jobs 2`, as a
SLURM array (docs/scale-out/sweep-array.sh on scripts/slurm-local.sh), on a two-worker Dask
LocalCluster and on a local Ray — timed, each report checked against the one-process run; then
the docs' Ray script (docs/scale-out/cv_ray.py) for real.

    python docs/results/scale_out.py ../shared/data/vulpi_terrain docs/results/scale-out

Run inside a private network namespace (regenerate.sh does: scripts/in-netns.sh), with this
interpreter holding touchstone, dask[distributed] and ray.
"""
import json
import os
import pathlib
import platform
import shlex
import shutil
import subprocess
import sys
import time

REPO = pathlib.Path(__file__).resolve().parents[2]
T = os.environ.get("TOUCHSTONE", str(REPO / "target" / "release" / "touchstone"))
GRID = "seed=1,2;window=1.5,1.7;features=none,spectrogram"
FOLDS = 3
FLAGS = "--epochs 10 --latency-calls 20"


def cpu():
    for line in open("/proc/cpuinfo"):
        if line.startswith("model name"):
            name = line.split(":", 1)[1].strip()
            break
    flags = open("/proc/cpuinfo").read()
    isa = "AVX-512" if "avx512f" in flags else "AVX2" if "avx2" in flags else "SSE"
    return f"{name}, {isa}, {os.cpu_count()} cores"


def without_timings(v):
    if isinstance(v, dict):
        return {k: without_timings(x) for k, x in v.items() if k not in ("latency_us", "samples_per_s", "train_s")}
    if isinstance(v, list):
        return [without_timings(x) for x in v]
    return v


def main(data_dir, out):
    out = pathlib.Path(out)
    runs = REPO / "runs" / "scale-out"
    shutil.rmtree(runs, ignore_errors=True)
    runs.mkdir(parents=True)
    data = f"vulpi:{pathlib.Path(data_dir).resolve()}"
    env = {**os.environ, "RAYON_NUM_THREADS": "1", "PATH": f"{pathlib.Path(T).resolve().parent}:{os.environ['PATH']}"}
    sweep = lambda folder, *extra: [T, "sweep", "--data", data, "--model", "haptr2-light", "--folds", str(FOLDS), "--out", str(folder), "--grid", GRID, *shlex.split(FLAGS), *extra]  # noqa: E731
    engines = []

    def record(engine, workers, folder, setup_s, wall_s, how):
        engines.append({"engine": engine, "workers": workers, "setup_s": round(setup_s, 2), "wall_s": round(wall_s, 1), "how": how, "folder": folder.name})
        print(f"{engine}: {wall_s:.1f} s (+{setup_s:.1f} s setup)", flush=True)

    def tasks(folder):
        lines = subprocess.run(sweep(folder, "--list-tasks"), check=True, capture_output=True, text=True, env=env).stdout.splitlines()
        return [shlex.split(line) + ["--threads", "1"] for line in lines]

    # 1. One process.
    t0 = time.perf_counter()
    subprocess.run(sweep(runs / "one"), check=True, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    record("one process (`sweep`)", 1, runs / "one", 0.0, time.perf_counter() - t0, "touchstone sweep ...")
    # 2. (point, fold) processes, two at a time.
    t0 = time.perf_counter()
    subprocess.run(sweep(runs / "jobs2", "--fold-tasks", "--jobs", "2"), check=True, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    record("processes (`sweep --fold-tasks --jobs 2`)", 2, runs / "jobs2", 0.0, time.perf_counter() - t0, "touchstone sweep ... --fold-tasks --jobs 2")
    # 3. SLURM: the docs' array script on a single-node cluster of this machine's 2 CPUs.
    slurm = [str(REPO / "scripts" / "slurm-local.sh")]
    t0 = time.perf_counter()
    subprocess.run([*slurm, "true"], check=True, env=env)
    setup = time.perf_counter() - t0
    wait = "for _ in $(seq 6000); do [[ -z $(squeue -h) ]] && break; sleep 0.5; done; [[ -z $(squeue -h) ]]"
    session = f"{REPO}/docs/scale-out/sweep-array.sh && {wait}"
    t0 = time.perf_counter()
    subprocess.run([*slurm, "bash", "-c", session], check=True, cwd=runs, env={**env, "DATA": data, "OUT": "slurm", "GRID": GRID, "FOLDS": str(FOLDS), "CV_FLAGS": FLAGS}, stdout=subprocess.DEVNULL)
    record("SLURM (`sbatch --array`, 2 CPUs)", 2, runs / "slurm", setup, time.perf_counter() - t0 - setup, "docs/scale-out/sweep-array.sh")
    # 4. Dask: the --list-tasks lines as tasks of a two-worker LocalCluster, then the merge.
    from dask.distributed import Client, LocalCluster

    t0 = time.perf_counter()
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None) as cluster, Client(cluster) as client:
        setup = time.perf_counter() - t0
        t0 = time.perf_counter()
        futures = [client.submit(subprocess.run, cmd, check=True, env=env, capture_output=True, pure=False) for cmd in tasks(runs / "dask")]
        client.gather(futures)
        subprocess.run(sweep(runs / "dask", "--merge"), check=True, env=env, stdout=subprocess.DEVNULL)
        record("Dask (`LocalCluster`, 2 workers)", 2, runs / "dask", setup, time.perf_counter() - t0, "client.submit(subprocess.run, task) per --list-tasks line")
    # 5. Ray: the same lines as Ray tasks.
    import ray

    t0 = time.perf_counter()
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    setup = time.perf_counter() - t0
    run_task = ray.remote(num_cpus=1)(lambda cmd: subprocess.run(cmd, check=True, env=env, capture_output=True).returncode)
    t0 = time.perf_counter()
    ray.get([run_task.remote(cmd) for cmd in tasks(runs / "ray")])
    subprocess.run(sweep(runs / "ray", "--merge"), check=True, env=env, stdout=subprocess.DEVNULL)
    record("Ray (`ray.init(num_cpus=2)`)", 2, runs / "ray", setup, time.perf_counter() - t0, "ray.remote task per --list-tasks line")
    ray.shutdown()

    one = without_timings(json.loads((runs / "one" / "report.json").read_text()))
    for e in engines:
        e["same_report"] = without_timings(json.loads((runs / e["folder"] / "report.json").read_text())) == one
        e["speedup_vs_one_process"] = round(engines[0]["wall_s"] / e["wall_s"], 2)
    assert all(e["same_report"] for e in engines), [e["engine"] for e in engines if not e["same_report"]]

    # The docs' Ray script, as it is, on the terrain set (5 folds, the same budget).
    ray_out = subprocess.run([sys.executable, str(REPO / "docs" / "scale-out" / "cv_ray.py")], check=True, capture_output=True, text=True, cwd=runs,
                             env={**env, "DATA": data, "OUT": "cv-ray", "CV_FLAGS": FLAGS, "RAY_CPUS": "2"}).stdout

    out.mkdir(parents=True, exist_ok=True)
    report = json.loads((runs / "one" / "report.json").read_text())
    summary = {"cpu": cpu(), "python": platform.python_version(), "grid": GRID, "folds": FOLDS, "flags": FLAGS, "engines": engines,
               "points": [{k: p[k] for k in ("name", "params", "mean_accuracy", "sd_accuracy", "mean_acc_min", "rank")} for p in report["points"]]}
    (out / "report.json").write_text(json.dumps(summary, indent=2) + "\n")
    for f in ("report.md", "ranking.png"):
        shutil.copy(runs / "one" / f, out / f"sweep-{f}")
    (out / "cv_ray.txt").write_text(ray_out)
    print(json.dumps(engines, indent=2))


if __name__ == "__main__":
    main(*sys.argv[1:3])
