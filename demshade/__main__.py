"""``python -m demshade``: the demshade command."""

from .cli.main import cli

cli(prog_name="demshade")
