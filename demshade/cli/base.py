"""Error translation, logging to stderr, and the command class every subcommand uses."""

import sys
import traceback
import warnings

import click

from ..errors import DemshadeError, DemshadeWarning, InputError


def translate_errors(invoke, ctx):
    """Run ``invoke(ctx)`` and turn errors into one line on stderr and an exit code.

    Usage errors (bad options) exit 2, runtime errors 1, Ctrl-C 130. An
    unexpected exception is reported in one line too; ``-vv`` shows its
    traceback.
    """
    try:
        return invoke(ctx)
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
        raise click.ClickException("out of memory; use a smaller --tile-size, fewer "
                                   "--workers or a lower --memory-limit") from None
    except Exception as e:  # last resort at the CLI edge only
        if (ctx.obj or {}).get("verbose", 0) >= 2:
            traceback.print_exc()
        raise click.ClickException(f"unexpected error: {type(e).__name__}: {e} "
                                   "(rerun with -vv for a traceback)") from None


class Command(click.Command):
    """A subcommand that translates its own errors (so ``rio shade`` behaves the same)."""

    def invoke(self, ctx):
        return translate_errors(super().invoke, ctx)


class Group(click.Group):
    """The ``demshade`` group; errors are translated as by :func:`translate_errors`."""

    def invoke(self, ctx):
        return translate_errors(super().invoke, ctx)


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
