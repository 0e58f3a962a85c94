#!/bin/bash
# sweep-array.sh: a sweep's (point, fold) tasks as one array, then its merge.
set -euo pipefail
DATA=${DATA:-vulpi:/data/vulpi_terrain} OUT=${OUT:-runs/sweep}
SWEEP=(touchstone sweep --data "$DATA" --model haptr2-light --folds "${FOLDS:-5}" --out "$OUT"
    --grid "${GRID:-seed=1,2,3;window=1.5,1.7}" ${CV_FLAGS:-})
mkdir -p logs
"${SWEEP[@]}" --list-tasks > "$OUT.tasks"
jid=$(sbatch --parsable --array=1-"$(wc -l < "$OUT.tasks")" --output=logs/sweep-%a.out \
    --wrap "eval \"\$(sed -n \${SLURM_ARRAY_TASK_ID}p '$OUT.tasks')\" --threads 1")
sbatch --dependency=afterok:"$jid" --output=logs/sweep-merge-%j.out --wrap "$(printf '%q ' "${SWEEP[@]}") --merge"
