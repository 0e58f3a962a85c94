#!/usr/bin/env bash
# The main job from a fresh clone, in one command: the first run fetches the MuJoCo library
# (scripts/setup-mujoco.sh, from its PyPI wheel) and builds the release binary; later runs find
# both in place (the build is incremental) and go straight to `touchstone demo`.
# Arguments pass through: scripts/demo.sh --quick --out runs/demo-quick
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup-mujoco.sh >&2
# Built the way the test command builds it (`cargo test --no-run` also makes
# target/release/touchstone): `cargo build` unifies features without the dev-dependencies and
# would compile the deep-learning stack a second time (~4 min) beside the tests' build.
cargo test --release --locked --workspace --features touchstone-cli/mujoco --no-run >&2
exec target/release/touchstone demo "$@"
