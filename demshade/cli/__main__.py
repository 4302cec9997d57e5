"""``python -m demshade.cli``: the demshade command."""

from .main import cli

cli(prog_name="demshade")
