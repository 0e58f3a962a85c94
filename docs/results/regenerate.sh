#!/usr/bin/env bash
# Regenerates every result under docs/results/ (run from the repository root, with
# ../shared/data beside it). Each block is also the exact command quoted in the result's README.
set -euo pipefail
cd "$(dirname "$0")/../.."
cargo build --release --workspace
T=target/release/touchstone
D=../shared/data
R=docs/results
export RAYON_NUM_THREADS=1

keep() { # keep(run_dir, result_dir): the reports, not the weights
    mkdir -p "$2"
    cp "$1"/report.json "$1"/report.md "$1"/confusion.png "$2"/
}

# Foundation issue, must-show 1: HAPTR2-Light, 5-fold grouped CV on Vulpi (~45 min on one core).
$T cv --data vulpi:$D/vulpi_terrain --model haptr2-light --folds 5 --out runs/vulpi-cv
keep runs/vulpi-cv $R/vulpi-haptr2-light-cv5

# Must-show 2: HAPTR-Light (and HAPTR2-Light) on the BasicMotions test split.
for m in haptr-light haptr2-light; do
    $T train --data "ts:$D/BasicMotions?modalities=acc:0-2,gyro:3-5" --model $m --out runs/bm-$m --no-resume
    keep runs/bm-$m $R/basicmotions-$m
done

# Must-show 3: iCub grasp, stratified 5-fold CV.
for m in haptr-light haptr2-light; do
    $T cv --data icub:$D/icub_grasp --model $m --folds 5 --out runs/icub-$m --no-resume
    keep runs/icub-$m $R/icub-$m-cv5
done

# Must-show 4/5: parameters and single-sample latency (+ training throughput) on the PUTany shape.
for m in haptr-light haptr2-light; do
    $T bench --model $m --shape 160x6 --classes 8 --calls 2000 --train-batch 128 --json $R/bench-$m-160x6.json
done
