#!/usr/bin/env bash
# CI's RUSTC_WORKSPACE_WRAPPER (see .ci/run): cargo calls it for the workspace's own crates
# only. Each crate is compiled by clippy-driver (rustc with clippy's lints, denied through
# CLIPPY_ARGS, as `cargo clippy` runs it) and then, for a library or binary, documented by
# rustdoc with warnings denied, against the dependencies this same build just compiled. So the
# lints, the docs and the release build (tests, binary, Python package) share one compile of the
# dependencies: `cargo clippy` and `cargo doc` would each compile them again in check mode.
set -euo pipefail
rustc=$1
shift

# A library's unit tests (`--test` on a `src/lib.rs`) are compiled at -O0: the crate is compiled
# a second time, with its `#[cfg(test)]` modules, for them alone, and at -O3 that second compile
# cost ~4x more. They are small known-answer tests that run in milliseconds; the libraries every
# test links, and the integration tests (which instantiate the engines' generic code themselves),
# stay at the release profile's level. A later `-C opt-level` overrides the profile's.
extra=()
if [[ " $* " == *" --test "* && " $* " == *"/src/lib.rs "* ]]; then
    extra=(-C opt-level=0)
fi
"${CLIPPY_DRIVER:?CLIPPY_DRIVER: the clippy-driver next to cargo}" "$rustc" "$@" "${extra[@]}"

# What cargo asks for besides compiling (versions, target info), tests, build scripts and
# examples: nothing to document.
crate="" kind="" src="" doc=(-D warnings)
: "${CI_DOC_DIR:?CI_DOC_DIR: where rustdoc writes}"
while (($#)); do
    arg=$1
    shift
    case $arg in
        -vV | -V | --version | --print* | --test) exit 0 ;;
        --crate-name) crate=$1; doc+=("$arg" "$1"); shift ;;
        --crate-type) kind=$1; doc+=("$arg" "$1"); shift ;;
        --edition=* | --cfg=* | --check-cfg=* | --extern=* | --cap-lints=* | -[ADWF]?*) doc+=("$arg") ;;
        --edition | --cfg | --check-cfg | -L | --extern | --cap-lints | -A | -D | -W | -F) doc+=("$arg" "$1"); shift ;;
        -L*) doc+=("$arg") ;;
        *.rs) src=$arg ;;
    esac
done
case $crate in build_script_* | "") exit 0 ;; esac
case $src in */examples/* | */benches/* | "") exit 0 ;; esac
case $kind in lib | rlib | bin | cdylib | proc-macro) ;; *) exit 0 ;; esac
# One folder per crate: crates documented at the same time share no file. rustdoc runs in the
# background, off the build's critical path (the crates that depend on this one start now, not
# after its docs): its stdio goes to files, so cargo does not wait for it, and it leaves
# `$crate.rc` (its exit status) beside `$crate.log`. scripts/ci-docs-wait.sh waits for every one
# and fails on any warning.
mkdir -p "$CI_DOC_DIR"
rm -f "$CI_DOC_DIR/$crate.rc"
touch "$CI_DOC_DIR/$crate.running"
rustdoc=$(dirname "$CLIPPY_DRIVER")/rustdoc
(
    rc=0
    "$rustdoc" "${doc[@]}" --out-dir "$CI_DOC_DIR/$crate" "$src" || rc=$?
    echo "$rc" >"$CI_DOC_DIR/$crate.rc"
    rm -f "$CI_DOC_DIR/$crate.running"
) </dev/null >"$CI_DOC_DIR/$crate.log" 2>&1 &
