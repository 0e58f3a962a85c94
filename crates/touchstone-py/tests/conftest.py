"""Shared fixtures: the real data in ../shared/data (a hard failure in CI when missing, a skip
elsewhere, as the Rust tests do) and the `touchstone` binary the CLI parity tests run."""
import os
import pathlib
import subprocess

import pytest

REPO = pathlib.Path(__file__).resolve().parents[3]


def shared_data():
    d = pathlib.Path(os.environ.get("TOUCHSTONE_SHARED_DATA", REPO.parent / "shared" / "data"))
    if d.is_dir():
        return d
    if os.environ.get("CI"):
        raise RuntimeError(f"{d} is missing: CI needs ../shared/data")
    pytest.skip(f"{d} is missing (the tests on real data need ../shared/data)")


@pytest.fixture
def shared():
    return shared_data()


def cargo_binary():
    """The cargo-built `touchstone` binary (TOUCHSTONE=PATH, else target/release/touchstone)."""
    exe = pathlib.Path(os.environ.get("TOUCHSTONE", REPO / "target" / "release" / "touchstone"))
    if not exe.exists():
        if os.environ.get("CI"):
            raise RuntimeError(f"{exe} is missing: build it first (cargo test --release builds it)")
        pytest.skip(f"{exe} is missing: cargo build --release -p touchstone-cli")
    return exe


def without_timings(v):
    """A report without what a run measures (latencies, training speed and time), at every
    depth: what two runs of the same work must agree on."""
    if isinstance(v, dict):
        return {k: without_timings(x) for k, x in v.items() if k not in ("latency_us", "samples_per_s", "train_s")}
    if isinstance(v, list):
        return [without_timings(x) for x in v]
    return v


@pytest.fixture
def cli():
    """Runs the `touchstone` binary (TOUCHSTONE=PATH, else target/release/touchstone)."""
    exe = cargo_binary()

    def run(*args):
        p = subprocess.run([str(exe), *map(str, args)], capture_output=True, text=True)
        assert p.returncode == 0, f"touchstone {' '.join(map(str, args))}: {p.stderr}"
        return p.stdout

    return run
