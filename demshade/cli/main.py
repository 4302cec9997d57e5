"""The ``demshade`` command group, error translation and logging to stderr.

Subcommands are imported when they run or their help is shown, never to list them:
``demshade --version`` and ``demshade --help`` load neither numpy, rasterio nor numba.
"""

import importlib
from collections.abc import MutableMapping

import click

from .. import __version__
from .base import Command, Group, setup_logging, translate_errors  # noqa: F401

#: every subcommand: the module under demshade.cli and the function that define it, and
#: its short help, which ``demshade --help`` lists without importing the module (a test
#: checks each against the command's own)
COMMANDS = {
    "animate": ("animate", "animate",
                "Frames of a rotating sun or the sun's path; GIF/WebP/APNG/MP4."),
    "composite": ("composite", "composite", "Multiply a shadow map onto imagery."),
    "hillshade": ("hillshade", "hillshade", "Local hillshade, as gdaldem computes it."),
    "horizon": ("horizon", "horizon", "Horizon angles toward N azimuths (one band each)."),
    "plan": ("shade", "plan", "Print the plan of a shade run; write nothing."),
    "shade": ("shade", "shade", "Cast soft shadows over a DEM."),
    "sky": ("sky", "sky", "Sky-view factor (sky light) of a DEM."),
    "sunhours": ("sunhours", "sunhours", "Hours of direct sun per day over a DEM."),
}


class LazyCommands(MutableMapping):
    """The group's ``commands``: every name of :data:`COMMANDS` is there, and its module is
    imported when the command itself is first looked up (``cli.commands["shade"]``)."""

    def __init__(self, table: dict):
        self.table = dict(table)
        self.loaded: dict = {}

    def __getitem__(self, name):
        if name not in self.loaded:
            if name not in self.table:
                raise KeyError(name)
            module, attr, _ = self.table[name]
            self.loaded[name] = getattr(importlib.import_module(f".{module}", __package__), attr)
        return self.loaded[name]

    def __setitem__(self, name, command):
        self.loaded[name] = command

    def __delitem__(self, name):
        if name not in self.loaded and name not in self.table:
            raise KeyError(name)
        self.loaded.pop(name, None)
        self.table.pop(name, None)

    def __iter__(self):
        yield from self.table
        yield from (name for name in self.loaded if name not in self.table)

    def __len__(self):
        return len(set(self.table) | set(self.loaded))

    def short_help(self, name: str, limit: int) -> str:
        """What ``--help`` lists for ``name``, importing nothing that is not loaded yet."""
        if name in self.loaded:
            return self.loaded[name].get_short_help_str(limit)
        return click.Command(name, help=self.table[name][2]).get_short_help_str(limit)


class LazyGroup(Group):
    """:class:`~demshade.cli.base.Group` whose commands come from a :class:`LazyCommands`."""

    def format_commands(self, ctx, formatter):
        commands = self.commands
        if not isinstance(commands, LazyCommands):
            return super().format_commands(ctx, formatter)
        names = [n for n in self.list_commands(ctx)
                 if n not in commands.loaded or not commands.loaded[n].hidden]
        if names:
            limit = formatter.width - 6 - max(len(n) for n in names)
            with formatter.section("Commands"):
                formatter.write_dl([(n, commands.short_help(n, limit)) for n in names])


@click.group(cls=LazyGroup, commands=LazyCommands(COMMANDS),
             context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, "--version", prog_name="demshade")
@click.pass_context
def cli(ctx):
    """Raytraced soft cast shadows over elevation models.

    \b
    demshade shade dem.tif -o shadow.tif
    demshade shade dem.tif -o shadow.tif --azimuth 135 --altitude 20 --dtype uint8
    demshade hillshade dem.tif -o hs.tif
    demshade sky dem.tif -o svf.tif
    demshade composite shadow.tif imagery.tif -o shaded.tif
    demshade animate dem.tif -o frames/ --frames 72 --gif sun.gif
    gdal_translate -of GTiff in.vrt /vsistdout/ | demshade shade - -o - > shadow.tif

    \b
    Exit codes: 0 success, 1 an input or output problem (bad input file; an
    output that cannot or must not be written: exists, is an input, a device,
    wrong extension, missing folder, closed stdout), 2 usage error (bad option
    value, options that conflict), 130 Ctrl-C, 143 SIGTERM, 129 SIGHUP
    (temporary files removed, nothing partial left).
    """
    from .. import kernels

    kernels.SKIP_BLAS_PROBE = True  # a process of our own: see kernels.SKIP_BLAS_PROBE
    ctx.ensure_object(dict)
