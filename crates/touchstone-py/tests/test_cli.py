"""The `touchstone` console command that `pip install` puts beside the interpreter: the Rust
binary's command line run by the extension module. It must be that command line exactly — the
same help for every subcommand, the same exit codes, the same models and reports."""
import json
import pathlib
import re
import subprocess
import sys

import pytest

from conftest import cargo_binary, without_timings

INSTALLED = pathlib.Path(sys.executable).parent / "touchstone"


def installed():
    if not INSTALLED.exists():
        pytest.fail(f"{INSTALLED} is missing: `pip install` should have put the console command there")
    return INSTALLED


def run(exe, *args, cwd=None):
    p = subprocess.run([str(exe), *map(str, args)], capture_output=True, text=True, cwd=cwd, env={"RAYON_NUM_THREADS": "1", "PATH": "/usr/bin:/bin"})
    return p.returncode, p.stdout, p.stderr


def subcommands(exe, prefix=()):
    """Every subcommand path, from the `Commands:` sections of the help, depth first."""
    _, out, _ = run(exe, *prefix, "--help")
    section = re.search(r"^Commands:\n((?:  .*\n)+)", out, re.M)
    names = [] if section is None else [line.split()[0] for line in section.group(1).splitlines() if line.split() and line.split()[0] != "help"]
    paths = []
    for name in names:
        paths.append((*prefix, name))
        paths.extend(subcommands(exe, (*prefix, name)))
    return paths


def test_every_subcommands_help_and_the_version_are_the_binarys():
    binary, pip = cargo_binary(), installed()
    paths = subcommands(binary)
    assert ("cv",) in paths and ("sweep",) in paths and ("simulate", "gripper") in paths and ("ros2", "node") in paths, paths
    # The installed command, one process per help text (as a user runs it): every subcommand.
    for path in [(), *paths]:
        assert run(pip, *path, "--help") == run(binary, *path, "--help"), path
    assert run(pip, "--version") == run(binary, "--version")
    # A refused flag: the same message and exit status (clap's 2), a refused input (1).
    assert run(pip, "train", "--bogus") == run(binary, "train", "--bogus")
    code, _, err = run(pip, "inspect", "ts:/nonexistent")
    assert (code, err) == run(binary, "inspect", "ts:/nonexistent")[::2] and code == 1 and err.startswith("error: "), err


def test_train_predict_and_cv_jobs_through_the_installed_command_give_what_the_binary_gives(shared, tmp_path):
    binary, pip = cargo_binary(), installed()
    data = f"ts:{shared / 'BasicMotions'}"
    outs = {}
    for name, exe in (("binary", binary), ("pip", pip)):
        out = tmp_path / name
        code, stdout, err = run(exe, "train", "--data", data, "--model", "haptr-light", "--epochs", "3", "--seed", "5", "--latency-calls", "5", "--out", out / "model")
        assert code == 0, err
        assert stdout.startswith("haptr-light: accuracy "), stdout
        code, stdout, err = run(exe, "predict", "--model", out / "model", "--input", data)
        assert code == 0, err
        outs[name] = (stdout, out)
        # `cv --jobs 2` starts its fold processes with the command that started it.
        code, _, err = run(exe, "cv", "--data", data, "--model", "haptr-light", "--epochs", "2", "--folds", "2", "--jobs", "2", "--latency-calls", "5", "--out", out / "cv")
        assert code == 0, err
    (pred_b, b), (pred_p, p) = outs["binary"], outs["pip"]
    assert pred_p == pred_b and len(pred_b.splitlines()) == 80
    assert (p / "model" / "model.bpk").read_bytes() == (b / "model" / "model.bpk").read_bytes()
    for report in ("model/report.json", "cv/report.json", "cv/fold-2/report.json"):
        assert without_timings(json.loads((p / report).read_text())) == without_timings(json.loads((b / report).read_text())), report
