#!/bin/bash
# cv-submit.sh: the fold array, then the merge once every task of it has succeeded.
set -euo pipefail
DATA=${DATA:-vulpi:/data/vulpi_terrain} OUT=${OUT:-runs/terrain-cv}
mkdir -p logs
jid=$(sbatch --parsable "$(dirname "$0")/cv-array.sh")
sbatch --dependency=afterok:"$jid" --output=logs/merge-%j.out \
    --wrap "touchstone cv --data '$DATA' --model haptr2-light --folds 5 --seed 42 ${CV_FLAGS:-} --merge '$OUT'"
