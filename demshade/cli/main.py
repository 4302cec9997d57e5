"""The ``demshade`` command group, error translation and logging to stderr."""

import sys
import traceback
import warnings

import click

from .. import __version__
from ..errors import DemshadeError, DemshadeWarning, InputError


class Group(click.Group):
    """Translates errors at the edge: one line on stderr and an exit code.

    Usage errors (bad options) exit 2, runtime errors 1, Ctrl-C 130. An
    unexpected exception is reported in one line too; ``-vv`` shows its
    traceback.
    """

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except (click.exceptions.Exit, click.exceptions.Abort, click.ClickException):
            raise
        except InputError as e:
            raise click.ClickException(str(e)) from None
        except DemshadeError as e:
            raise click.ClickException(str(e)) from None
        except KeyboardInterrupt:
            click.echo("demshade: interrupted; no output was written", err=True)
            sys.exit(130)
        except MemoryError:
            raise click.ClickException("out of memory; use a smaller --tile-size or fewer "
                                       "--workers") from None
        except Exception as e:  # last resort at the CLI edge only
            if (ctx.obj or {}).get("verbose", 0) >= 2:
                traceback.print_exc()
            raise click.ClickException(f"unexpected error: {type(e).__name__}: {e} "
                                       "(rerun with -vv for a traceback)") from None


def setup_logging(ctx, verbose: int, quiet: bool):
    """Route demshade warnings to stderr as one line each (none with ``-q``)."""
    ctx.ensure_object(dict)
    ctx.obj["verbose"] = verbose
    ctx.obj["quiet"] = quiet

    def show(message, category, filename, lineno, file=None, line=None):
        if quiet:
            return
        kind = "warning" if issubclass(category, DemshadeWarning) else category.__name__
        click.echo(f"demshade: {kind}: {message}", err=True)

    warnings.showwarning = show
    warnings.simplefilter("always", DemshadeWarning)


@click.group(cls=Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, "--version", prog_name="demshade")
@click.pass_context
def cli(ctx):
    """Raytraced soft cast shadows over elevation models.

    \b
    demshade shade dem.tif -o shadow.tif
    demshade shade dem.tif -o shadow.tif --azimuth 135 --altitude 20 --dtype uint8
    """
    ctx.ensure_object(dict)


from .animate import animate  # noqa: E402
from .composite import composite  # noqa: E402
from .hillshade import hillshade  # noqa: E402
from .shade import shade  # noqa: E402
from .sky import sky  # noqa: E402

cli.add_command(shade)
cli.add_command(hillshade)
cli.add_command(sky)
cli.add_command(composite)
cli.add_command(animate)
