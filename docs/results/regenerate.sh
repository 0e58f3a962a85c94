#!/usr/bin/env bash
# Regenerates the results under docs/results/ (run from the repository root, with
# ../shared/data beside it): `regenerate.sh [all|vulpi|small|bench|demo|sim|classic|robust|regress|stiffness|cluster|fusion|fast|rosbag|python|scale|train-engine|terrain|terrain-best|ros2|classical-folders|onnx|novelty|adapt|adapt-seeds|adapt-sweep|novelty-scores|scale-out|roofline]`. Each block is the exact
# command quoted in docs/results/README.md.
set -euo pipefail
cd "$(dirname "$0")/../.."
# TOUCHSTONE=path/to/binary runs an already built binary (no build step).
if [[ -z ${TOUCHSTONE:-} ]]; then
    scripts/setup-mujoco.sh
    cargo build --release --workspace --features touchstone-cli/mujoco
fi
T=${TOUCHSTONE:-target/release/touchstone}
D=../shared/data
R=docs/results
part=${1:-all}
export RAYON_NUM_THREADS=1

keep() { # keep(run_dir, result_dir): the reports, not the weights
    mkdir -p "$2"
    cp "$1"/report.json "$1"/report.md "$1"/confusion.png "$2"/
}
keep_all() { # keep_all(run_dir, result_dir): every report and picture of a run
    mkdir -p "$2"
    cp "$1"/report.json "$1"/report.md "$1"/*.png "$2"/
}

if [[ $part == all || $part == vulpi ]]; then
    # HAPTR2-Light, 5-fold grouped CV on Vulpi (about 8 min on one core on the fast engine).
    $T cv --data vulpi:$D/vulpi_terrain --model haptr2-light --folds 5 --out runs/vulpi-cv --no-resume
    keep runs/vulpi-cv $R/vulpi-haptr2-light-cv5
    # The same on burn's engine, for the wall-clock beside it (about 50 min).
    $T cv --data vulpi:$D/vulpi_terrain --model haptr2-light --folds 5 --out runs/vulpi-cv-burn --no-resume --engine burn
    keep runs/vulpi-cv-burn $R/vulpi-haptr2-light-cv5-burn
    # Every other method on the same grouped folds (same seed).
    $T compare --data vulpi:$D/vulpi_terrain --methods rocket,minirocket,rocket-per-channel,1nn-dtw,knn-dtw,knn-dtw-band,tcn-light,tcn-base \
        --folds 5 --out runs/compare-vulpi
    mkdir -p $R/compare-vulpi && cp runs/compare-vulpi/report.json runs/compare-vulpi/report.md runs/compare-vulpi/*.png $R/compare-vulpi/
    # HAPTR-Light on the same folds (about 4 min on the fast engine; it was left out while a
    # 5-fold CV of it took 50 minutes on burn's).
    $T compare --data vulpi:$D/vulpi_terrain --methods haptr-light --folds 5 --out runs/compare-vulpi-haptr
    mkdir -p $R/compare-vulpi-haptr && cp runs/compare-vulpi-haptr/report.json runs/compare-vulpi-haptr/report.md runs/compare-vulpi-haptr/*.png $R/compare-vulpi-haptr/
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

if [[ $part == all || $part == fast ]]; then
    # The fast CPU inference path beside burn's forward pass, in the same run, one thread:
    # every model family, untrained, on the same 160 x 6 input with 8 classes.
    for m in haptr-light haptr2-light haptr-base haptr2-base haptr-large haptr2-large; do
        $T bench --model $m --shape 160x6 --classes 8 --calls 20000 --json $R/bench-fast-$m-160x6.json
    done
    for m in tcn-light tcn-base tcn-large cnn-rnn cnn cnn-lstm cnn-bilstm fusion-late fusion-moe fusion-mid fusion-lmf; do
        $T bench --model $m --shape 160x6 --classes 8 --calls 3000 --json $R/bench-fast-$m-160x6.json
    done
fi

if [[ $part == all || $part == demo ]]; then
    # The main job: simulated terrain (4000 steps), HAPTR2-Light, held-out test, noise sweep.
    $T demo --out runs/demo
    keep runs/demo $R/demo
    cp runs/demo/noise.png $R/demo/
fi

if [[ $part == all || $part == sim ]]; then
    # 5000 gripper episodes per shape: throughput, diverged draws, the hold-phase k-bin table,
    # and `inspect` (which rejects any NaN/Inf) on the result.
    mkdir -p $R/simulation
    for s in box ball cylinder; do
        /usr/bin/time -f "wall %e s, user %U s, max RSS %M kB" \
            $T simulate gripper --shapes $s --episodes 5000 --seed 1 --out runs/sim_$s > $R/simulation/gripper-$s.txt 2> runs/sim_$s.log
        tail -1 runs/sim_$s.log >> $R/simulation/gripper-$s.txt
        $T inspect npz:runs/sim_$s >> $R/simulation/gripper-$s.txt
    done
    /usr/bin/time -f "wall %e s, user %U s, max RSS %M kB" \
        $T simulate terrain --episodes 4000 --seed 1 --out runs/sim_terrain > $R/simulation/terrain.txt 2> runs/sim_terrain.log
    tail -1 runs/sim_terrain.log >> $R/simulation/terrain.txt
    $T inspect npz:runs/sim_terrain >> $R/simulation/terrain.txt
fi

if [[ $part == all || $part == classic ]]; then
    # Classical baselines: single-query latency on the PUTany shape (3443 random training series
    # of 160x6, 8 classes, one thread), and the method comparison on BasicMotions.
    for m in knn-dtw knn-dtw-band 1nn-dtw rocket rocket-per-channel minirocket; do
        $T bench --model $m --shape 160x6 --classes 8 --train 3443 --json $R/bench-$m-160x6.json
    done
    # aeon's KNN-DTW and ROCKET on the same shape, beside ours (needs `pip install aeon==1.6.0`).
    NUMBA_NUM_THREADS=1 OMP_NUM_THREADS=1 python docs/results/aeon_bench.py
    $T compare --data "ts:$D/BasicMotions?modalities=acc:0-2,gyro:3-5" \
        --methods haptr-light,haptr2-light,rocket,rocket-per-channel,minirocket,knn-dtw,1nn-dtw --raw --out runs/compare-bm
    mkdir -p $R/compare-basicmotions
    cp runs/compare-bm/report.json runs/compare-bm/report.md runs/compare-bm/*.png $R/compare-basicmotions/
    # The classical methods on the demo's simulated terrain set and split (run `demo` first).
    $T compare --data npz:runs/demo/data --methods rocket,minirocket,knn-dtw-band,knn-dtw,1nn-dtw --seed 1 --out runs/compare-simterrain
    mkdir -p $R/compare-simterrain
    cp runs/compare-simterrain/report.json runs/compare-simterrain/report.md runs/compare-simterrain/*.png $R/compare-simterrain/
    $T compare --data npz:runs/demo/data --methods rocket,minirocket,knn-dtw-band,knn-dtw,1nn-dtw --seed 1 --raw --out runs/compare-simterrain-raw
    mkdir -p $R/compare-simterrain-raw
    cp runs/compare-simterrain-raw/report.json runs/compare-simterrain-raw/report.md runs/compare-simterrain-raw/*.png $R/compare-simterrain-raw/
    $T compare --data npz:runs/demo/data --methods tcn-light,tcn-base,cnn-rnn --seed 1 --out runs/compare-simterrain-deep
    mkdir -p $R/compare-simterrain-deep
    cp runs/compare-simterrain-deep/report.json runs/compare-simterrain-deep/report.md runs/compare-simterrain-deep/*.png $R/compare-simterrain-deep/
fi

if [[ $part == all || $part == robust ]]; then
    # Robustness on the demo's simulated terrain split (run `demo` first). The ablation trains
    # HAPTR-Light on force, torque and both with the demo's budget; its force+torque model is the
    # no-MAL model beside the demo's HAPTR2-Light. Then HAPTR2-Light again with 33 % of the
    # training samples' leading modality noised or zeroed (thesis section 7.1.3).
    SIM=npz:runs/demo/data
    FIX="--epochs 21 --batch-size 32 --patience 12 --seed 1"
    $T ablation --data $SIM --model haptr-light $FIX --out runs/sim-ablation
    mkdir -p $R/ablation-sim && cp runs/sim-ablation/report.json runs/sim-ablation/report.md $R/ablation-sim/
    lead=$(python3 -c "import json; print(json.load(open('runs/sim-ablation/report.json'))['leading_modality'])")
    $T train --data $SIM --model haptr2-light $FIX --augment degrade=0.33 --leading-modality $lead --out runs/sim-haptr2-aug
    for pair in haptr2-light:runs/demo/model haptr-light:runs/sim-ablation/force+torque haptr2-light-aug:runs/sim-haptr2-aug; do
        name=${pair%%:*}; dir=${pair#*:}
        $T robustness --model $dir --data $SIM --scenarios N,U,0,RN,RU --sweep uniform:0:0.25:11 --sweep gaussian:0:1.5:7 \
            --payload 0:2:11 --seed 1 --out runs/robust-sim-$name
        keep_all runs/robust-sim-$name $R/robustness-sim-$name
    done
    # Vulpi: HAPTR2-Light and HAPTR-Light on a grouped 20 % hold-out (no force sensor: no payload).
    for m in haptr2-light haptr-light; do
        $T train --data vulpi:$D/vulpi_terrain --model $m --out runs/vulpi-$m --no-resume
        $T robustness --model runs/vulpi-$m --data vulpi:$D/vulpi_terrain --scenarios N,U,0,RN,RU \
            --sweep uniform:0:0.25:11 --sweep gaussian:0:1.5:7 --seed 1 --out runs/robust-vulpi-$m
        keep_all runs/robust-vulpi-$m $R/robustness-vulpi-$m
    done
fi

if [[ $part == all || $part == regress ]]; then
    # The stiffness regressors on Covid3Month (own train/test split, default budget).
    for m in cnn cnn-lstm cnn-bilstm; do
        $T train --data ts:$D/Covid3Month --model $m --out runs/covid-$m --no-resume
        mkdir -p $R/covid3month-$m && cp runs/covid-$m/report.json runs/covid-$m/report.md runs/covid-$m/predicted.png $R/covid3month-$m/
    done
    # Stiffness from 1200 simulated box squeezes (held-out 20 %), 60 epochs.
    $T simulate gripper --shapes box --episodes 1200 --seed 5 --out runs/grip1200
    for m in cnn cnn-lstm; do
        $T train --data npz:runs/grip1200 --model $m --epochs 60 --out runs/grip1200-$m --no-resume
        mkdir -p $R/stiffness-box1200-$m && cp runs/grip1200-$m/report.json runs/grip1200-$m/report.md runs/grip1200-$m/predicted.png $R/stiffness-box1200-$m/
    done
    $T compare --data ts:$D/Covid3Month --methods rocket,minirocket,knn-dtw,1nn-dtw,cnn,cnn-lstm,cnn-bilstm --raw --seed 0 --out runs/compare-covid
    mkdir -p $R/compare-covid3month && cp runs/compare-covid/report.json runs/compare-covid/report.md $R/compare-covid3month/
fi

if [[ $part == all || $part == stiffness ]]; then
    # Stiffness estimation, the issue's protocol: 5-fold CV on 5000 box episodes (30 epochs, about
    # 35 min per model on one core).
    $T simulate gripper --shapes box --episodes 5000 --seed 21 --out runs/grip5000
    for m in cnn-lstm cnn cnn-bilstm; do
        $T cv --data npz:runs/grip5000 --model $m --folds 5 --epochs 30 --out runs/stiff-cv-$m --no-resume
        mkdir -p $R/stiffness-cv5-$m && cp runs/stiff-cv-$m/report.json runs/stiff-cv-$m/report.md runs/stiff-cv-$m/predicted.png $R/stiffness-cv5-$m/
    done
    # Shape generalisation (thesis table 5.2): trained on all three shapes, scored per shape.
    $T simulate gripper --shapes box,ball,cylinder --episodes 2100 --seed 22 --out runs/grip-shapes
    $T train --data npz:runs/grip-shapes --model cnn-lstm --epochs 30 --out runs/stiff-shapes --no-resume
    mkdir -p $R/stiffness-shapes && cp runs/stiff-shapes/report.json runs/stiff-shapes/report.md runs/stiff-shapes/predicted.png $R/stiffness-shapes/
    # Sim-to-real (thesis table 5.3) with the shifted simulated domain as the "real" gripper.
    $T simulate gripper --shapes box --episodes 2000 --seed 21 --out runs/grip2000
    $T simulate gripper --shapes box --episodes 500 --seed 23 --domain shifted --out runs/grip-shifted
    $T sim2real --data npz:runs/grip2000 --real npz:runs/grip-shifted --model cnn-lstm --epochs 30 --n 0,50,100,150,200 --out runs/stiff-s2r
    mkdir -p $R/stiffness-sim2real && cp runs/stiff-s2r/report.json runs/stiff-s2r/report.md runs/stiff-s2r/curve.png $R/stiffness-sim2real/
fi

if [[ $part == all || $part == cluster ]]; then
    # Unsupervised recognition on BiGS V2: all six files pooled, 51 objects, every method, 5 seeds.
    B="bigs2:$D/bigs_v2?label=object&split=pooled"
    $T cluster --data "$B" --method all --clusters 51 --seeds 5 --dec-epochs 30 --out runs/cluster-bigs
    keep_all runs/cluster-bigs $R/cluster-bigs
    # The same with rank-scaled electrodes (robust to their heavy tails).
    $T cluster --data "$B" --method kmeans,ward,spectral,dec-latent --clusters 51 --seeds 5 --scale quantile --dec-epochs 30 --out runs/cluster-bigs-quantile
    keep_all runs/cluster-bigs-quantile $R/cluster-bigs-quantile
    # The baselines on truncated-SVD-reduced inputs (10 dimensions), as the thesis runs them.
    $T cluster --data "$B" --method kmeans,gmm,birch,agglomerative,ward,spectral --clusters 51 --seeds 5 --svd 10 --out runs/cluster-bigs-svd10
    keep_all runs/cluster-bigs-svd10 $R/cluster-bigs-svd10
    # One palm orientation at a time (an object's readings share little across orientations).
    for p in down 45 side; do
        $T cluster --data "$B&palm=$p" --method all --clusters 51 --seeds 5 --dec-epochs 30 --out runs/cluster-bigs-$p
        keep_all runs/cluster-bigs-$p $R/cluster-bigs-palm-$p
    done
    # Silhouette analysis (thesis table 5.4).
    $T silhouette --data "$B" --method dec-latent --clusters 2..7 --dec-epochs 30 --out runs/silhouette-bigs
    keep_all runs/silhouette-bigs $R/silhouette-bigs
    # k-means on the UCR sets against Holder et al. 2023 (fit on train, score test, z-normalised series).
    for s in ArrowHead GunPoint ItalyPowerDemand OSULeaf; do
        $T cluster --data ts:$D/$s --method kmeans --scale series --seeds 5 --out runs/cluster-$s
        keep_all runs/cluster-$s $R/cluster-ucr-$s
    done
fi

if [[ $part == all || $part == fusion ]]; then
    # Multi-modal fusion (thesis chapter 7) on three real data sets: BiGS V2 slip with the three
    # fingers (static readings; the own split tests on 10 unseen objects), iCub grasps with joint
    # encoders and taxels (variable length), Vulpi terrain with the IMU (50 Hz) and the wheel
    # service (15 Hz) each read at its own rate (rates=native: nothing resampled).
    BIGS="bigs2:$D/bigs_v2"; ICUB="icub:$D/icub_grasp/iCubGraspDataset"; VULPI="vulpi:$D/vulpi_terrain?rates=native"
    # 5-fold CV of the four fusions (thesis tables 7.1-7.3; grouped by object / 5 s partition).
    for pair in "bigs:$BIGS" "icub:$ICUB" "vulpi:$VULPI"; do
        name=${pair%%:*}; spec=${pair#*:}
        for m in late moe mid lmf; do
            $T cv --data "$spec" --model fusion-$m --folds 5 --seed 1 --out runs/fusion-cv-$name-$m --no-resume
            keep runs/fusion-cv-$name-$m $R/fusion-cv-$name-$m
        done
    done
    # BiGS V2 slip on the unseen-object files (train files -> test files), three seeds each.
    for m in late moe mid lmf; do
        for s in 1 2 3; do
            $T train --data "$BIGS" --model fusion-$m --seed $s --out runs/fusion-bigs-$m-s$s --no-resume
            keep runs/fusion-bigs-$m-s$s $R/fusion-bigs-unseen-$m-s$s
        done
    done
    # Degradation heat maps (N, U, 0, RN, RU x every modality subset; MoE gate weights under
    # each) of the seed-1 models, then the same models trained with 33 % of the samples'
    # leading modality (best alone, from a fusion-mid ablation) noised or zeroed (tables 7.4-7.6).
    for pair in "bigs:$BIGS" "icub:$ICUB" "vulpi:$VULPI"; do
        name=${pair%%:*}; spec=${pair#*:}
        $T ablation --data "$spec" --model fusion-mid --seed 1 --out runs/fusion-ablation-$name
        mkdir -p $R/fusion-ablation-$name && cp runs/fusion-ablation-$name/report.json runs/fusion-ablation-$name/report.md $R/fusion-ablation-$name/
        lead=$(python3 -c "import json; print(json.load(open('runs/fusion-ablation-$name/report.json'))['leading_modality'])")
        for m in late moe mid lmf; do
            if [[ $name == bigs ]]; then
                dir=runs/fusion-bigs-$m-s1
            else
                dir=runs/fusion-$name-$m
                $T train --data "$spec" --model fusion-$m --seed 1 --out $dir --no-resume
            fi
            $T train --data "$spec" --model fusion-$m --seed 1 --augment degrade=0.33 --leading-modality $lead --out $dir-aug --no-resume
            for d in $dir $dir-aug; do
                tag=${d#runs/}
                $T robustness --model $d --data "$spec" --scenarios N,U,0,RN,RU --sweep uniform:0:0.25:11 --seed 1 --out runs/robust-$tag
                keep_all runs/robust-$tag $R/robustness-$tag
                cp $d/report.json $R/robustness-$tag/train-report.json
            done
        done
    done
    python3 $R/fusion_tables.py
fi

if [[ $part == all || $part == rosbag ]]; then
    # ROS 2 bags: load time of the 18 MCAP bags beside the CSV runs they were written from (one
    # core, three runs each), then a replay of every bag through HAPTR-Light into MCAP.
    mkdir -p $R/rosbag
    : > $R/rosbag/load.txt
    for spec in rosbag:$D/vulpi_bags rosbag:$D/vulpi_bags_sqlite3 vulpi:$D/vulpi_terrain; do
        for i in 1 2 3; do
            echo "$spec $(taskset -c 0 $T inspect $spec | grep -E '^(samples|loaded)' | tr -s ' ' | tr '\n' ' ')" >> $R/rosbag/load.txt
        done
    done
    $T train --data "rosbag:$D/vulpi_bags?stride=0.5" --model haptr-light --epochs 5 --out runs/rosbag-haptr-light --no-resume
    keep runs/rosbag-haptr-light $R/rosbag/haptr-light
    taskset -c 0 $T predict --model runs/rosbag-haptr-light --input rosbag:$D/vulpi_bags --stride 5 --out runs/rosbag-replay.mcap > $R/rosbag/replay.json
fi

if [[ $part == all || $part == python ]]; then
    # The Python package's per-call cost against the same call timed in Rust, and import time
    # (a venv of its own; the wheel builds from this target directory).
    python3 -m venv runs/venv-py
    MATURIN_PEP517_ARGS="--features mujoco" runs/venv-py/bin/pip install --quiet ./crates/touchstone-py
    runs/venv-py/bin/python crates/touchstone-py/bench/bench.py --out $R/python --calls 3000
fi

if [[ $part == all || $part == novelty || $part == adapt || $part == adapt-seeds || $part == adapt-sweep || $part == novelty-scores ]]; then
    # Issue 35 on the wheeled-robot terrain set, leave one terrain out (HAPTR2-Light with the
    # spectrogram front-end, one thread): how well the novelty score flags the unseen terrain
    # (docs/results/novelty-loco), and learning it from a minute of driving with the exemplar
    # memory against retraining from scratch (docs/results/adapt). The package in a venv of its
    # own, as the python block.
    python3 -m venv runs/venv-py
    MATURIN_PEP517_ARGS="--features mujoco" runs/venv-py/bin/pip install --quiet ./crates/touchstone-py
    if [[ $part == all || $part == novelty ]]; then
        runs/venv-py/bin/python $R/novelty_loco.py $D/vulpi_terrain $R/novelty-loco
    fi
    if [[ $part == all || $part == adapt ]]; then
        runs/venv-py/bin/python $R/adapt_loco.py $D/vulpi_terrain $R/adapt
    fi
    # The same study over five seeds, without its curves and memory sweep (docs/results/adapt-seeds).
    if [[ $part == all || $part == adapt-seeds ]]; then
        runs/venv-py/bin/python $R/adapt_seeds.py $D/vulpi_terrain $R/adapt-seeds
    fi
    # The sweeps behind adapt's defaults: memory size, length, distillation (docs/results/adapt-sweep).
    if [[ $part == all || $part == adapt-sweep ]]; then
        runs/venv-py/bin/python $R/adapt_sweep.py $D/vulpi_terrain $R/adapt-sweep
    fi
    # Which novelty score: the candidates on the same base models (docs/results/novelty-scores).
    if [[ $part == all || $part == novelty-scores ]]; then
        runs/venv-py/bin/python $R/novelty_scores.py $D/vulpi_terrain $R/novelty-scores
    fi
fi

if [[ $part == all || $part == roofline ]]; then
    # Issue 37 (docs/results/roofline.md): each model's single-sample latency, batch-256
    # throughput and training samples/s beside its roofline (its work at this core's measured
    # peaks), one thread, on every kernel set this CPU runs (TOUCHSTONE_KERNELS), then the
    # reference PyTorch's training step and forward pass on the same instruction sets in the
    # same run (PYTHON_TORCH names a Python with torch). BEFORE=path/to/an/older/touchstone measures that build too, on
    # the same kernel sets (it must know TOUCHSTONE_KERNELS: 2026-12-24 or later), between the two (the before/after rows). Output: $R/roofline/<machine>/,
    # <machine> from ROOFLINE_MACHINE (default: the instruction set the fast path picks).
    sets=$(grep -qw avx512f /proc/cpuinfo && echo "avx512 avx2" || echo avx2)
    machine=${ROOFLINE_MACHINE:-${sets%% *}}
    out=$R/roofline/$machine
    mkdir -p $out
    lscpu | grep -E "Model name|CPU family|^Model:|Flags" | sed -E 's/^(Flags: +).*/\1(see below)/' >$out/cpu.txt
    { grep -m1 -ow -E "avx512f|avx2|fma" /proc/cpuinfo | sort -u | tr '\n' ' '; echo; } >>$out/cpu.txt
    for m in haptr-light haptr2-light haptr2-base tcn-light cnn-rnn; do
        for k in $sets; do
            TOUCHSTONE_KERNELS=$k $T bench --model $m --shape 160x6 --classes 8 --calls 5000 --train-batch 64 --json $out/$m-160x6-$k.json
        done
        if [[ -n ${BEFORE:-} ]]; then
            for k in $sets; do
                TOUCHSTONE_KERNELS=$k $BEFORE bench --model $m --shape 160x6 --classes 8 --calls 5000 --train-batch 64 --json $out/$m-160x6-before-$k.json
            done
        fi
    done
    # PyTorch on each instruction set too (ATen's own dispatch: ATEN_CPU_CAPABILITY).
    for k in $sets; do
        ATEN_CPU_CAPABILITY=$k ${PYTHON_TORCH:-python3} $R/torch_train_bench.py --shape 160x6 --classes 8 --batch 64 --inference --calls 2000 \
            --json $out/torch-160x6-$k.json
    done
fi

if [[ $part == all || $part == scale || $part == scale-out ]]; then
    # Issue 36's worked sweep on every engine (one process, --fold-tasks, SLURM, Dask, Ray) and
    # the docs' Ray script, in a private network namespace (docs/results/scale-out/,
    # docs/scale-out.md). Ray is large: a venv of its own, not CI's. SLURM: slurm-wlm and munge.
    python3 -m venv runs/venv-scale
    MATURIN_PEP517_ARGS="--features mujoco" runs/venv-scale/bin/pip install --quiet ./crates/touchstone-py "dask[distributed]==2026.11.0" "ray==2.61.0"
    TOUCHSTONE=$T RAY_USAGE_STATS_ENABLED=0 scripts/in-netns.sh runs/venv-scale/bin/python $R/scale_out.py $D/vulpi_terrain $R/scale-out
fi

if [[ $part == all || $part == scale ]]; then
    # Issue 21's classical and scale-out figures (docs/results/scale.md).
    mkdir -p $R/scale
    # MiniROCKET on 25,000 random windows of 170 x 10 (the softmax head above 10,000 series).
    $T bench --model minirocket --shape 170x10 --classes 5 --train 25000 --json $R/scale/bench-minirocket-170x10-25000.json
    # ROCKET's single-query latency, short and long series, back to back.
    for s in 30x6 160x6; do
        $T bench --model rocket --shape $s --classes 4 --train 100 --json $R/scale/bench-rocket-$s.json
    done
    # The two heads on the same terrain folds (0.1 s stride: ~4,400 training windows per fold).
    $T compare --data vulpi:$D/vulpi_terrain --methods minirocket,minirocket-softmax --folds 5 --out runs/heads-vulpi
    keep_all runs/heads-vulpi $R/scale/heads-vulpi
    # MiniROCKET at a 0.02 s stride (~21,000 training windows per fold: the softmax head).
    $T compare --data "vulpi:$D/vulpi_terrain?stride=0.02" --methods minirocket --folds 5 --out runs/minirocket-vulpi-stride002
    keep_all runs/minirocket-vulpi-stride002 $R/scale/minirocket-vulpi-stride002
    # cv --jobs 2 against --jobs 1 (one thread per fold), wall clock into a JSON.
    cv_bm() { $T cv --data "ts:$D/BasicMotions?modalities=acc:0-2,gyro:3-5" --model haptr-light --folds 4 --epochs 15 --seed 1 --latency-calls 50 --no-resume --out "$@"; }
    t0=$(date +%s.%N); cv_bm runs/cv-jobs1 --jobs 1; t1=$(date +%s.%N); cv_bm runs/cv-jobs2 --jobs 2; t2=$(date +%s.%N)
    python3 - "$t0" "$t1" "$t2" runs/cv-jobs1/report.json runs/cv-jobs2/report.json $R/scale/cv-jobs.json <<'PY'
import json, sys
t0, t1, t2 = map(float, sys.argv[1:4])
a, b = (json.load(open(p)) for p in sys.argv[4:6])
same = [fa["accuracy"] == fb["accuracy"] and fa["acc_min"] == fb["acc_min"] for fa, fb in zip(a["folds"], b["folds"])]
json.dump({"jobs1_s": t1 - t0, "jobs2_s": t2 - t1, "speedup": (t1 - t0) / (t2 - t1), "fold_accuracies": [f["accuracy"] for f in a["folds"]],
           "identical_folds": all(same)}, open(sys.argv[6], "w"), indent=1)
PY
fi

if [[ $part == all || $part == train-engine ]]; then
    # The fast training engine beside burn (docs/results/train-engine.md), three runs each.
    mkdir -p $R/train-engine
    # Each run ends with the reference PyTorch step (docs/results/torch_train_bench.py; PYTHON_TORCH
    # names a Python with torch installed: PyPI's build, which runs on the CPU).
    for i in 1 2 3; do
        for m in haptr-light haptr2-light; do
            $T bench --model $m --shape 160x6 --classes 8 --train-batch 128 --calls 200 --json $R/train-engine/bench-$m-160x6-run$i.json
        done
        ${PYTHON_TORCH:-python3} $R/torch_train_bench.py --shape 160x6 --classes 8 --batch 128 --json $R/train-engine/torch-160x6-run$i.json
    done
fi

if [[ $part == all || $part == terrain-best ]]; then
    # The best configuration on the wheeled-robot terrain set (docs/results/terrain.md): HAPTR2-Light
    # on the published spectrogram (0.4 s Hamming frames every 0.2 s: 7 frames of 10 channels x
    # 11 bins), grouped 5-fold CV, the default recipe (about 2.5 min on one core).
    $T cv --data vulpi:$D/vulpi_terrain --model haptr2-light --features spectrogram --folds 5 --out runs/terrain-best --no-resume
    keep runs/terrain-best $R/terrain-best
fi

if [[ $part == all || $part == terrain ]]; then
    # docs/results/terrain.md: the spectrogram CNN and HAPTR2 on spectral tokens, three seeds each
    # (seed 42 of HAPTR2 is terrain-best), the last epoch instead of the best one, bands as
    # modalities; the spectrogram CNN through `compare` on the same folds as every other row.
    V=vulpi:$D/vulpi_terrain
    for s in 42 1 2; do
        $T cv --data $V --model cnn-spectrogram --folds 5 --seed $s --out runs/terrain-cnn-spectrogram-s$s --no-resume
        keep runs/terrain-cnn-spectrogram-s$s $R/terrain/cnn-spectrogram-s$s
        $T cv --data $V --model haptr2-light --features spectrogram --keep-epoch last --folds 5 --seed $s --out runs/terrain-haptr2-last-s$s --no-resume
        keep runs/terrain-haptr2-last-s$s $R/terrain/haptr2-light-spectrogram-last-s$s
    done
    for s in 1 2; do
        $T cv --data $V --model haptr2-light --features spectrogram --folds 5 --seed $s --out runs/terrain-haptr2-s$s --no-resume
        keep runs/terrain-haptr2-s$s $R/terrain/haptr2-light-spectrogram-s$s
    done
    $T cv --data $V --model haptr2-light --features spectrogram:group=band --folds 5 --out runs/terrain-haptr2-band --no-resume
    keep runs/terrain-haptr2-band $R/terrain/haptr2-light-spectrogram-band-s42
    $T compare --data $V --methods cnn-spectrogram --folds 5 --out runs/terrain-compare-cnn-spectrogram
    keep_all runs/terrain-compare-cnn-spectrogram $R/terrain/compare-cnn-spectrogram
    # Streaming latency of a terrain-best fold model, front-end included: 3,000 raw rows of one run.
    python3 $R/terrain_table.py rows $D/vulpi_terrain/PLOUGHED/imu_1.csv $D/vulpi_terrain/PLOUGHED/pro_1.csv 3000 \
        | taskset -c 0 $T predict --model runs/terrain-best/fold-1 --input - --stream > runs/terrain-stream.jsonl
    python3 $R/terrain_table.py latency runs/terrain-stream.jsonl > $R/terrain/stream-latency.json
    python3 $R/terrain_table.py table > $R/terrain.md
fi

if [[ $part == all || $part == ros2 ]]; then
    # The live node's latency (issue 32): play -> node -> echo, three processes in a private
    # network namespace, the node pinned to core 0 and play and echo to core 1. HAPTR2-Light
    # trained on the two sqlite3 bags, with resample=hold (the node classifies a window when its
    # last clock message arrives) and with the default linear resampling (it waits for the next
    # wheel message); played at the recorded rate (one 20 s run) and as fast as possible (all 18
    # MCAP bags).
    rm -rf runs/ros2 && mkdir -p runs/ros2
    for r in hold linear; do
        $T train --data "rosbag:$D/vulpi_bags_sqlite3?topics=/imu/data,/wheels/joint_states&resample=$r" --model haptr2-light \
            --epochs 3 --latency-calls 10 --out runs/ros2/model-$r --no-resume
    done
    live() { # live(run_dir, model, bag, rate, seconds)
        mkdir -p "$1"
        scripts/in-netns.sh bash -c "
            taskset -c 1 $T ros2 echo /touchstone/prediction --timeout $5 --out $1/echo.jsonl > /dev/null &
            taskset -c 0 $T ros2 node --model $2 --max-seconds $5 > $1/node.json &
            taskset -c 1 $T ros2 play $3 --rate $4 > $1/play.json
            wait"
    }
    live runs/ros2/hold-rate1 runs/ros2/model-hold "rosbag:$D/vulpi_bags/CONCRETE/run_1" 1 25
    live runs/ros2/linear-rate1 runs/ros2/model-linear "rosbag:$D/vulpi_bags/CONCRETE/run_1" 1 25
    # All 18 bags (820 s recorded) 20 times as fast (1,000 IMU messages a second), then as fast
    # as play publishes (best effort: what the node cannot take in time is lost, and counted).
    live runs/ros2/hold-rate20 runs/ros2/model-hold "rosbag:$D/vulpi_bags" 20 50
    live runs/ros2/hold-rate0 runs/ros2/model-hold "rosbag:$D/vulpi_bags" 0 15
    python3 $R/ros2_latency.py $R/ros2 "$(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs), $(grep -q avx512f /proc/cpuinfo && echo AVX-512 || echo AVX2)" \
        "hold, recorded rate:runs/ros2/hold-rate1" "linear, recorded rate:runs/ros2/linear-rate1" \
        "hold, --rate 20 (18 bags):runs/ros2/hold-rate20" "hold, --rate 0 (18 bags):runs/ros2/hold-rate0"
fi

if [[ $part == all || $part == classical-folders ]]; then
    # Classical methods as model folders beside HAPTR2-Light (issue 33): 1,000 simulated
    # foot-terrain windows of 160 x 6 (force/torque), each method trained into a folder
    # (HAPTR2-Light for 20 epochs: its size and speed do not depend on them), then
    # `bench --model DIR`: folder size, load time (read, checksum, decode), single-sample
    # latency of a raw window (standardiser included), one thread.
    $T simulate terrain --episodes 1000 --seed 1 --out runs/folders/terrain > /dev/null
    mkdir -p $R/classical-folders
    for m in rocket rocket-per-channel minirocket minirocket-softmax knn-dtw 1nn-dtw knn-dtw-band haptr2-light; do
        extra=()
        [[ $m == haptr2-light ]] && extra=(--epochs 20 --no-resume)
        $T train --data npz:runs/folders/terrain --model $m --latency-calls 20 --out runs/folders/$m "${extra[@]}" > /dev/null
        $T bench --model runs/folders/$m --calls 1000 --json $R/classical-folders/$m.json > /dev/null
    done
    python3 - "$R/classical-folders" "$(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs), $(grep -q avx512f /proc/cpuinfo && echo AVX-512 || echo AVX2)" <<'PY' > $R/classical-folders/README.md
import json, pathlib, sys
d, cpu = pathlib.Path(sys.argv[1]), sys.argv[2]
print("# Classical model folders beside HAPTR2-Light\n")
print(f"`docs/results/regenerate.sh classical-folders` on {cpu}, one thread: 800 training windows of")
print("simulated foot-terrain force/torque (160 x 6), `touchstone bench --model DIR --calls 1000`.\n")
print("| model | folder | exemplar memory | load | latency median / p99 | + novelty's memory distance | batch-256 throughput |")
print("|---|---|---|---|---|---|---|")
for m in ["rocket", "rocket-per-channel", "minirocket", "minirocket-softmax", "knn-dtw", "1nn-dtw", "knn-dtw-band", "haptr2-light"]:
    b = json.loads((d / f"{m}.json").read_text())
    kib = b["folder_bytes"] / 1024
    lat = b["latency_us"]
    memory = f"{b['memory_bytes'] / 1024:,.0f} KiB" if b.get("memory_bytes") else "none"
    novelty = f"{b['memory_distance_us']:,.0f} µs" if b.get("memory_distance_us") else "—"
    print(f"| `{m}` | {kib:,.0f} KiB | {memory} | {b['load_ms']:.1f} ms | {lat['median']:,.0f} / {lat['p99']:,.0f} µs | {novelty} | {b['throughput_per_s']:,.0f} /s |")
print("\n`folder` is what predicting needs (`model.json` and the weights). The exemplar memory")
per_class = json.loads(pathlib.Path("runs/folders/haptr2-light/model.json").read_text())["exemplars"]["per_class"]
print(f"(`exemplars.safetensors`, {per_class} windows per class) serves `adapt` and the novelty score, whose memory")
print("distance adds the time in its column to each prediction; a folder copied without it scores novelty")
print("by the energy alone.")
PY
fi

if [[ $part == all || $part == onnx ]]; then
    # Exported graphs in ONNX Runtime beside Touchstone's fast path (issue 34): HAPTR-Light,
    # HAPTR2-Light and TCN-Light trained for 20 epochs on 1,000 simulated foot-terrain windows
    # (160 x 6), each exported with `touchstone export`; one thread each. ONNX Runtime: the
    # single-sample latency of the `--batch 1` graph (1,000 calls after 100 warm-up calls) and
    # the batch-256 throughput of the dynamic one; Touchstone: `bench --model DIR`, the same run.
    # Needs a Python with onnxruntime (PYTHON=..., default .ci/run's .venv-ci).
    PY=${PYTHON:-.venv-ci/bin/python}
    $T simulate terrain --episodes 1000 --seed 1 --out runs/onnx/terrain > /dev/null
    mkdir -p $R/onnx
    for m in haptr-light haptr2-light tcn-light; do
        $T train --data npz:runs/onnx/terrain --model $m --epochs 20 --no-resume --latency-calls 20 --out runs/onnx/$m > /dev/null
        $T export --model runs/onnx/$m --out runs/onnx/$m.onnx > /dev/null
        $T export --model runs/onnx/$m --batch 1 --out runs/onnx/$m-1.onnx > /dev/null
        $T bench --model runs/onnx/$m --calls 1000 --json $R/onnx/$m-touchstone.json > /dev/null
    done
    $PY - runs/onnx $R/onnx "$(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs), $(grep -q avx512f /proc/cpuinfo && echo AVX-512 || echo AVX2)" <<'PY'
import json, pathlib, statistics, sys, time
import numpy as np, onnxruntime as ort
runs, out, cpu = pathlib.Path(sys.argv[1]), pathlib.Path(sys.argv[2]), sys.argv[3]
rng = np.random.default_rng(0)
opts = ort.SessionOptions()
opts.intra_op_num_threads = opts.inter_op_num_threads = 1
rows = ["| model | ONNX Runtime latency median / p99 | Touchstone fast path | ONNX Runtime batch-256 | Touchstone batch-256 | graph |", "|---|---|---|---|---|---|"]
for m in ["haptr-light", "haptr2-light", "tcn-light"]:
    one = ort.InferenceSession(str(runs / f"{m}-1.onnx"), opts, providers=["CPUExecutionProvider"])
    dyn = ort.InferenceSession(str(runs / f"{m}.onnx"), opts, providers=["CPUExecutionProvider"])
    _, t, c = one.get_inputs()[0].shape
    x1 = rng.standard_normal((1, t, c), dtype=np.float32)
    for _ in range(100):
        one.run(None, {"signal": x1})
    lat = []
    for _ in range(1000):
        s = time.perf_counter_ns()
        one.run(None, {"signal": x1})
        lat.append((time.perf_counter_ns() - s) / 1e3)
    lat.sort()
    xb = rng.standard_normal((256, t, c), dtype=np.float32)
    dyn.run(None, {"signal": xb})
    reps = []
    for _ in range(10):
        s = time.perf_counter()
        dyn.run(None, {"signal": xb})
        reps.append(256 / (time.perf_counter() - s))
    r = {"model": m, "onnxruntime": ort.__version__, "threads": 1, "latency_us": {"median": statistics.median(lat), "p99": lat[int(0.99 * len(lat))]},
         "throughput_per_s": statistics.median(reps), "graph_bytes": (runs / f"{m}.onnx").stat().st_size, "cpu": cpu}
    (out / f"{m}-onnxruntime.json").write_text(json.dumps(r, indent=2) + "\n")
    b = json.loads((out / f"{m}-touchstone.json").read_text())
    rows.append(f"| `{m}` | {r['latency_us']['median']:,.0f} / {r['latency_us']['p99']:,.0f} µs | {b['latency_us']['median']:,.0f} / {b['latency_us']['p99']:,.0f} µs "
                f"| {r['throughput_per_s']:,.0f} /s | {b['throughput_per_s']:,.0f} /s | {r['graph_bytes'] / 1024:,.0f} KiB |")
text = [f"# Exported graphs in ONNX Runtime beside Touchstone's fast path\n",
        f"`docs/results/regenerate.sh onnx` on {cpu}, one thread, ONNX Runtime {ort.__version__} (CPU provider):",
        "160 x 6 raw windows (simulated foot-terrain force/torque), models trained 20 epochs on 800 of them.",
        "Latency: one sample per call (the `--batch 1` graph; Touchstone: `bench --model DIR --calls 1000`, the",
        "standardiser included in both; ONNX Runtime is timed around `InferenceSession.run` from Python, so its",
        "figures include the binding's few microseconds per call). Throughput: batches of 256 (the dynamic graph).\n", *rows]
(out / "README.md").write_text("\n".join(text) + "\n")
print("\n".join(text))
PY
fi
