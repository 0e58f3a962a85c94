"""aeon's KNN-DTW and ROCKET on the PUTany shape, timed the way `touchstone bench` times ours.

3443 random training series of 6 x 160 (N(0, 1)), 8 classes; one query (U(-2, 2)) at a time;
one thread (n_jobs=1, NUMBA_NUM_THREADS=1); numba compilation done before timing. Writes
docs/results/aeon-160x6.json. Run from the repository root with aeon 1.6 installed:

    NUMBA_NUM_THREADS=1 OMP_NUM_THREADS=1 python docs/results/aeon_bench.py
"""
import json, os, statistics, sys, time
import numpy as np
import aeon
from aeon.classification.distance_based import KNeighborsTimeSeriesClassifier
from aeon.transformations.collection.convolution_based import Rocket

rng = np.random.default_rng(42)
n, c, t, classes = 3443, 6, 160, 8
X = rng.standard_normal((n, c, t))
y = np.arange(n) % classes
queries = rng.uniform(-2, 2, (12, c, t))


def timed(f, calls):
    f(0)  # warm-up (numba compilation)
    us = []
    for i in range(calls):
        t0 = time.perf_counter()
        f(i)
        us.append((time.perf_counter() - t0) * 1e6)
    us.sort()
    return {"median": statistics.median(us), "p99": us[min(len(us) - 1, int(0.99 * len(us)))], "calls": calls}


out = {"aeon": aeon.__version__, "numpy": np.__version__, "python": sys.version.split()[0],
       "shape": [t, c], "train_series": n, "load_1min": os.getloadavg()[0]}
for name, params in [("knn-dtw", {}), ("knn-dtw-band", {"window": 0.1})]:
    clf = KNeighborsTimeSeriesClassifier(n_neighbors=3, distance="dtw", distance_params=params, n_jobs=1).fit(X, y)
    out[name] = timed(lambda i: clf.predict(queries[i % len(queries)][None]), 10 if params else 5)
    print(name, out[name], flush=True)
rocket = Rocket(n_kernels=10000, n_jobs=1, random_state=0).fit(X[:10])
out["rocket-transform"] = timed(lambda i: rocket.transform(queries[i % len(queries)][None]), 50)
print("rocket-transform", out["rocket-transform"], flush=True)
out["load_1min_end"] = os.getloadavg()[0]
with open("docs/results/aeon-160x6.json.tmp", "w") as f:
    json.dump(out, f, indent=1)
os.replace("docs/results/aeon-160x6.json.tmp", "docs/results/aeon-160x6.json")
