#!/usr/bin/env bash
# The main job from a fresh clone, in one command: the first run fetches the MuJoCo library
# (scripts/setup-mujoco.sh, from its PyPI wheel) and builds the release binary; later runs find
# both in place (the build is incremental) and go straight to `touchstone demo`.
# Arguments pass through: scripts/demo.sh --quick --out runs/demo-quick
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup-mujoco.sh >&2
# The same features as the test command, so the demo and the tests share one build.
cargo build --release --locked --workspace --features touchstone-cli/mujoco >&2
exec target/release/touchstone demo "$@"
