#!/usr/bin/env bash
# Regenerates the results under docs/results/ (run from the repository root, with
# ../shared/data beside it): `regenerate.sh [all|vulpi|small|bench]`. Each block is the exact
# command quoted in docs/results/README.md.
set -euo pipefail
cd "$(dirname "$0")/../.."
cargo build --release --workspace
T=target/release/touchstone
D=../shared/data
R=docs/results
part=${1:-all}
export RAYON_NUM_THREADS=1

keep() { # keep(run_dir, result_dir): the reports, not the weights
    mkdir -p "$2"
    cp "$1"/report.json "$1"/report.md "$1"/confusion.png "$2"/
}

if [[ $part == all || $part == vulpi ]]; then
    # HAPTR2-Light, 5-fold grouped CV on Vulpi (about 45 min on one core).
    $T cv --data vulpi:$D/vulpi_terrain --model haptr2-light --folds 5 --out runs/vulpi-cv --no-resume
    keep runs/vulpi-cv $R/vulpi-haptr2-light-cv5
fi

if [[ $part == all || $part == small ]]; then
    # HAPTR-Light and HAPTR2-Light on the BasicMotions test split.
    for m in haptr-light haptr2-light; do
        $T train --data "ts:$D/BasicMotions?modalities=acc:0-2,gyro:3-5" --model $m --out runs/bm-$m --no-resume
        keep runs/bm-$m $R/basicmotions-$m
    done
    # iCub grasp, stratified 5-fold CV (each trial is its own group).
    for m in haptr-light haptr2-light; do
        $T cv --data icub:$D/icub_grasp --model $m --folds 5 --out runs/icub-$m --no-resume
        keep runs/icub-$m $R/icub-$m-cv5
    done
fi

if [[ $part == all || $part == bench ]]; then
    # Parameters, single-sample latency and training throughput on the PUTany shape.
    for m in haptr-light haptr2-light; do
        $T bench --model $m --shape 160x6 --classes 8 --calls 2000 --train-batch 128 --json $R/bench-$m-160x6.json
    done
fi
