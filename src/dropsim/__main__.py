"""`python -m dropsim ...` runs the command line."""

from .cli.main import app

app()
