"""Click options shared by every subcommand (rio conventions)."""

import click

overwrite_opt = click.option("--overwrite", is_flag=True,
                             help="Replace the output file if it exists.")
output_opt = click.option("-o", "--output", "output", required=True,
                          type=click.Path(dir_okay=False), help="Output GeoTIFF path.")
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
        click.option("--min-light", default=0.0, show_default=True, type=click.FloatRange(0, 1),
                     help="Floor of the multiplier, so shadows are never black."),
        click.option("--gamma", default=1.0, show_default=True,
                     type=click.FloatRange(min=0, min_open=True),
                     help="Multiply in linear light decoded with this gamma (2.2 as rayshader's "
                          "add_shadow); 1 = plain multiply."),
    ]):
        f = opt(f)
    return f
