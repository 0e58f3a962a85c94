"""The `touchstone` console command that `pip install` puts on PATH (and `python -m touchstone`):
the Rust binary's command line, run by the extension module in this process, so one build
serves `import touchstone` and `touchstone cv ...` alike.
"""
import signal
import sys

from . import _native


def main(argv=None):
    """Runs `touchstone ARGS...` (`argv` defaults to `sys.argv[1:]`) and exits with its status."""
    args = sys.argv[1:] if argv is None else list(argv)
    # Ctrl-C stops the work at once, as it stops the binary: Python's own handler would only run
    # once the Rust call returned.
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    # `cv --jobs` starts its fold processes with this interpreter and this package.
    relaunch = [sys.executable, "-m", "touchstone"]
    sys.exit(_native.cli_main(["touchstone", *args], relaunch))
