#!/usr/bin/env bash
# Runs CMD... inside a private network namespace of its own: only a loopback interface, up and
# with multicast on (DDS discovery multicasts), and no route to anywhere else. Every run of
# `touchstone ros2 node|play|echo` on our machines — tests, benchmarks, tries by hand — goes
# through this script, so nothing that speaks DDS can reach a network. Several processes that
# must see each other run under one call (e.g. `scripts/in-netns.sh bash -c 'A & B & wait'`).
# As root it uses `unshare --net`; otherwise a user namespace maps the caller to root first.
set -euo pipefail
if (($# == 0)); then
    echo "usage: scripts/in-netns.sh CMD [ARGS...]" >&2
    exit 2
fi
inner='ip link set lo up && ip link set lo multicast on && exec "$@"'
if [[ $(id -u) == 0 ]]; then
    exec unshare --net -- bash -c "$inner" in-netns "$@"
else
    exec unshare --user --map-root-user --net -- bash -c "$inner" in-netns "$@"
fi
