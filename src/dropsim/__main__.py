"""`python -m dropsim ...` runs the command line."""

from .cli.main import run

run()
