"""Exceptions and warnings raised by demshade.

The library raises these; only :mod:`demshade.cli` turns them into messages and
exit codes. None of them imports click.
"""


class DemshadeError(Exception):
    """Base class of every error demshade raises on purpose."""


class InputError(DemshadeError, ValueError):
    """A parameter or an input raster is unusable (bad value, bad file)."""


class OutputError(DemshadeError):
    """The output cannot be written (exists, unwritable, same as input)."""


class DemshadeWarning(UserWarning):
    """Something was assumed on the user's behalf (no CRS, polar latitudes, ...)."""
