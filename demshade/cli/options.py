"""Click options shared by every subcommand (rio conventions)."""

import math

import click


class FiniteFloat(click.FloatRange):
    """A float option that must be a finite number (and within an optional range).

    click's ``float`` and ``FloatRange`` accept ``nan`` (every comparison with it is
    false, so no range rejects it) and ``inf``. Every float option of every command
    uses this type instead: NaN and +-inf are usage errors (exit 2) naming the option.
    """

    name = "float"

    def convert(self, value, param, ctx):
        try:
            number = float(value)
        except (TypeError, ValueError):
            return super().convert(value, param, ctx)  # click's own "is not a valid float"
        if not math.isfinite(number):
            self.fail(f"{value!r} is not a finite number.", param, ctx)
        return super().convert(value, param, ctx)

    def _describe_range(self):  # the "[...]" in --help
        if self.min is None and self.max is None:
            return "finite"
        return super()._describe_range()


#: Any finite float.
FINITE = FiniteFloat()

overwrite_opt = click.option("--overwrite", is_flag=True,
                             help="Replace the output file if it exists.")
output_opt = click.option("-o", "--output", "output", required=True,
                          type=click.Path(), help="Output GeoTIFF path.")
creation_opt = click.option("--co", "--profile", "creation_options", multiple=True,
                            metavar="NAME=VALUE",
                            help="GDAL creation option, repeatable (e.g. --co COMPRESS=LZW).")
verbose_opt = click.option("-v", "--verbose", count=True,
                           help="Report the plan (cell size, reach, halo, tiles); -vv adds "
                                "tracebacks on errors.")
quiet_opt = click.option("-q", "--quiet", is_flag=True,
                         help="No progress bar, no warnings.")
band_opt = click.option("-b", "--band", default=None, type=click.IntRange(1),
                        help="DEM band to shade (required when the raster has several).")
workers_opt = click.option("-j", "--workers", type=click.IntRange(1), default=None,
                           help="Worker threads (default: all cores).")


def composite_opts(f):
    """Options of a multiply-composite over imagery (composite, shade/animate --over)."""
    for opt in reversed([
        click.option("--resampling", default="bilinear", show_default=True,
                     type=click.Choice(["nearest", "bilinear", "cubic", "cubic_spline",
                                        "lanczos", "average"]),
                     help="How the shadow is resampled onto the imagery's grid."),
        click.option("--stretch", is_flag=True,
                     help="Stretch the shadow to its own min..max first (the article's "
                          "-normalize)."),
        click.option("--min-light", default=0.0, show_default=True, type=FiniteFloat(0, 1),
                     help="Floor of the multiplier, so shadows are never black."),
        click.option("--gamma", default=1.0, show_default=True,
                     type=FiniteFloat(min=0, min_open=True),
                     help="Multiply in linear light decoded with this gamma (2.2 as rayshader's "
                          "add_shadow); 1 = plain multiply."),
    ]):
        f = opt(f)
    return f

json_opt = click.option("--json", "as_json", is_flag=True,
                        help="Print a one-line JSON summary of the run on stdout.")


def check_stdout(output, as_json, quicklook=None):
    """``-o -`` owns stdout: refuse what would also write there or read the output back."""
    from ..errors import UsageError

    if output == "-" and as_json:
        raise UsageError("--json and -o - both write to stdout; write the raster to a file")
    if output == "-" and quicklook:
        raise UsageError("--quicklook reads the output back; write the raster to a file")
    if output == "-" or as_json:  # a closed stdout (>&-): exit 1 now, not a lost result
        from .base import require_stdout
        require_stdout("the raster" if output == "-" else "the JSON summary")


def emit_json(report, inputs: dict):
    """The run summary as one JSON line on stdout."""
    import json
    import math

    def clean(v):
        if isinstance(v, float) and not math.isfinite(v):
            return None if math.isnan(v) else "inf"
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items()}
        if isinstance(v, (list, tuple)):
            return [clean(x) for x in v]
        return v

    doc = {"inputs": inputs, "options": report.options, "shape": list(report.shape),
           "cells": report.cells, "tiles": report.tiles, "tile_size": report.tile_size,
           "workers": report.workers,
           "estimated_memory_mb": None if report.memory_mb is None else round(report.memory_mb),
           "estimated_seconds": None if report.estimated_seconds is None
           else round(report.estimated_seconds, 2),
           "halo": dict(zip(("top", "bottom", "left", "right"), report.halo_max, strict=True)),
           "reach_m": report.reach_m, "sun": report.sun, "notes": report.notes,
           "seconds": round(report.seconds, 4), "output": report.output,
           "cells_in_shadow": report.cells_in_shadow,
           "valid_cells": report.valid_cells}
    from .. import writing
    from ..errors import OutputError
    from .base import echo_out
    try:
        echo_out(json.dumps(clean(doc), default=str), "the JSON summary")
    except OutputError as e:
        # stdout failed after the raster was written (>/dev/full, a closed pipe: a closed
        # stdout, >&-, is refused before any work): exit 1, and the line says what is kept
        outs = report.output if isinstance(report.output, (list, tuple)) else [report.output]
        done = [o for o in outs if o is not None and o != "-" and o in writing.published]
        if not done:
            raise
        why = str(e).removeprefix("-: ")
        raise OutputError(f"{done[0]}{' and the other outputs' if len(done) > 1 else ''}: "
                          f"written, but {why}") from None

cog_opt = click.option("--cog", is_flag=True,
                       help="Write a Cloud Optimized GeoTIFF with overviews (GDAL's COG driver; "
                            "--co then takes COG options such as BLOCKSIZE, COMPRESS).")

memory_opt = click.option("--memory-limit", "memory_limit", default=None,
                          type=FiniteFloat(min=0, min_open=True), metavar="MB",
                          help="Peak memory budget, MB (default 1200): tiles shrink, then "
                               "workers drop, to fit it.")


# -- shading options shared by shade, animate and sky ------------------------------------
lambert_opt = click.option("--lambert", is_flag=True,
                           help="Multiply by the cosine of the sun's incidence angle on the "
                                "slope (absolute, not rescaled to the scene's maximum).")
sun_diameter_opt = click.option("--sun-diameter", default=0.533, show_default=True,
                                type=FiniteFloat(0, 20),
                                help="Angular diameter of the sun, degrees (0 = point light, "
                                     "hard shadows).")
rays_opt = click.option("-r", "--rays", default=10, show_default=True, type=click.IntRange(1),
                        help="Shadow rays across the sun's disc (intensity levels 0, "
                             "1/rays .. 1).")
analytic_opt = click.option("--analytic", is_flag=True,
                            help="Exact fraction of the disc above the horizon instead of "
                                 "counted rays (not with --method reference).")


def quality_option(text):
    """``--quality`` with a command's own description of its presets."""
    return click.option("--quality", type=click.Choice(["draft", "default", "exact"]),
                        default="default", show_default=True,
                        help=f"Speed/accuracy preset: {text} (see README, Accuracy and speed).")


quality_opt = quality_option("default = the exact trace (it traces only what the scene needs; "
                             "exact is the same), draft = a one-pass sweep, or the exact trace "
                             "where the scene's reach makes that cheaper")
sky_quality_opt = quality_option("draft = a one-pass sweep, default = a four-pass sweep, exact = "
                                 "the exact trace")
METHOD_HELP = {
    "reference": "one stepped march per ray (the oracle)",
    "march": "one stepped march per cell",
    "exact": "per-patch exact trace per cell",
    "sweep": "O(n) hull sweep + exact near field",
    "local": "rays over -90..90 deg with a one-cell reach (the article's local slope "
             "shading, no cast shadows)",
}


def method_opt(choices=("reference", "march", "exact", "sweep", "local")):
    """``--method`` restricted to ``choices``."""
    text = "; ".join(f"{c} = {METHOD_HELP[c]}" for c in choices)
    return click.option("--method", type=click.Choice(list(choices)), default=None,
                        help=f"Kernel: {text}. Default: from --quality.")


zscale_opt = click.option("-z", "--zscale", default=None,
                          type=FiniteFloat(min=0, min_open=True),
                          help="Metres per elevation unit (0.3048 for feet). Default: the "
                               "band's unit (m, ft, US survey foot, ...), else the CRS's vertical "
                               "or linear unit, metres for geographic CRSs; said on stderr when "
                               "not the metre.")
curvature_opt = click.option("--curvature/--no-curvature", default=None,
                             help="Force Earth curvature and refraction (k = 0.13) on or off. "
                                  "Default: on when the bulge at the longest possible shadow "
                                  "would change the result.")
tile_size_opt = click.option("--tile-size", type=click.IntRange(16), default=None,
                             help="Tile edge, cells (each tile is padded by the halo its "
                                  "shadows need). Default: 512; sun hours enlarge their tiles "
                                  "toward twice a low sun's halo, memory allowing.")
quicklook_opt = click.option("--quicklook", type=click.Path(), default=None,
                             help="Also write a grey preview image (.png, .jpg, .webp; at most "
                                  "2048 px).")


def dtype_opt(default="float32", what="output"):
    """``--dtype`` of intensity rasters: float32 0..1 or uint8 0..254 (255 = nodata)."""
    return click.option("--dtype", type=click.Choice(["float32", "uint8"]), default=default,
                        show_default=True,
                        help=f"{what.capitalize()} data type: float32 0..1, or uint8 0..254 "
                             "with 255 = nodata.")


def stacked(*opts):
    """One decorator applying ``opts`` in the order listed (as stacked ``@`` lines would)."""
    def apply(f):
        for opt in reversed(opts):
            f = opt(f)
        return f
    return apply


#: The raster-run options of the horizon-based commands (shade, horizon, sunhours, sky), in
#: their --help order.
run_opts = stacked(zscale_opt, curvature_opt, band_opt, workers_opt, tile_size_opt, memory_opt)
#: The writing and reporting tail of horizon, sunhours and sky, in their --help order.
write_opts = stacked(creation_opt, cog_opt, overwrite_opt, json_opt, verbose_opt, quiet_opt)
