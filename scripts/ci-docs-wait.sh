#!/usr/bin/env bash
# Waits for the rustdoc runs scripts/ci-rustc-wrapper.sh started in the background (one per
# workspace crate, `$CI_DOC_DIR/CRATE.running` while it runs), then fails, printing its
# warnings, if any crate's docs did not build cleanly.
set -euo pipefail
: "${CI_DOC_DIR:?CI_DOC_DIR: where the rustdoc runs of the wrapper write}"
for _ in $(seq 1 1200); do
    compgen -G "$CI_DOC_DIR/*.running" >/dev/null || break
    sleep 0.5
done
if compgen -G "$CI_DOC_DIR/*.running" >/dev/null; then
    echo "rustdoc still running after 10 minutes: $(ls "$CI_DOC_DIR"/*.running)" >&2
    exit 1
fi
shopt -s nullglob
rcs=("$CI_DOC_DIR"/*.rc)
if ((${#rcs[@]} == 0)); then
    echo "no rustdoc ran (is RUSTC_WORKSPACE_WRAPPER set?)" >&2
    exit 1
fi
failed=0
for rc in "${rcs[@]}"; do
    crate=$(basename "$rc" .rc)
    if [[ $(cat "$rc") != 0 ]]; then
        echo "rustdoc failed for $crate:" >&2
        cat "$CI_DOC_DIR/$crate.log" >&2
        failed=1
    fi
done
echo "rustdoc: ${#rcs[@]} crates documented"
exit "$failed"
