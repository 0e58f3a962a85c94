"""`python -m touchstone ARGS...`: the `touchstone` command (see `_cli`)."""
from touchstone._cli import main

main()
