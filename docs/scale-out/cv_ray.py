# cv_ray.py: one fold per Ray task, then the merge (`python cv_ray.py`; on a Ray cluster:
# RAY_ADDRESS=... python cv_ray.py). DATA, OUT and CV_FLAGS choose what is cross-validated.
import os
import shlex
import subprocess

import ray

DATA = os.environ.get("DATA", "vulpi:/data/vulpi_terrain")
OUT = os.environ.get("OUT", "runs/terrain-cv")
CV = ["touchstone", "cv", "--data", DATA, "--model", "haptr2-light", "--folds", "5", "--seed", "42",
      "--out", OUT, *shlex.split(os.environ.get("CV_FLAGS", ""))]


@ray.remote(num_cpus=1)
def fold(k: int) -> str:
    done = subprocess.run(CV + ["--fold", str(k), "--threads", "1"], check=True, capture_output=True, text=True)
    return done.stdout.strip()


ray.init(num_cpus=int(os.environ.get("RAY_CPUS", os.cpu_count())), include_dashboard=False)
for line in ray.get([fold.remote(k) for k in range(1, 6)]):
    print(line)
print(subprocess.run(CV + ["--merge"], check=True, capture_output=True, text=True).stdout.strip())
