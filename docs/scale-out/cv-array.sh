#!/bin/bash
# cv-array.sh: one fold per array task (submit it with cv-submit.sh, which merges afterwards).
#SBATCH --job-name=terrain-cv
#SBATCH --array=1-5
#SBATCH --cpus-per-task=1
#SBATCH --mem=4G
#SBATCH --time=02:00:00
#SBATCH --output=logs/%x-%a.out
set -euo pipefail
# What to cross-validate; sbatch passes the submitting shell's environment to the tasks.
DATA=${DATA:-vulpi:/data/vulpi_terrain} OUT=${OUT:-runs/terrain-cv}
CV=(touchstone cv --data "$DATA" --model haptr2-light --folds 5 --seed 42 --out "$OUT" ${CV_FLAGS:-})
"${CV[@]}" --fold "$SLURM_ARRAY_TASK_ID" --threads "$SLURM_CPUS_PER_TASK"
