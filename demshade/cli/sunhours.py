"""``demshade sunhours``: hours of direct sun per day over a DEM."""

import click

from .base import Command
from .horizon import report_lines
from .options import (
    FiniteFloat,
    analytic_opt,
    check_stdout,
    emit_json,
    method_opt,
    output_opt,
    quality_option,
    rays_opt,
    run_opts,
    sun_diameter_opt,
    write_opts,
)
from .shade import planning_bar, progress_bar

sun_quality_opt = quality_option("default = each time step's horizon interpolated between "
                                 "--directions azimuths (exact traces), draft = the same with "
                                 "the one-pass sweep where cheaper, exact = one exact horizon "
                                 "per time step")


@click.command(cls=Command, short_help="Hours of direct sun per day over a DEM.")
@click.argument("dem", type=click.Path(dir_okay=True, allow_dash=True))
@output_opt
@click.option("--date", "date", required=True, metavar="YYYY-MM-DD",
              help="The day (or the first day, with --to).")
@click.option("--to", "to", default=None, metavar="YYYY-MM-DD",
              help="The last day (inclusive): the output is the mean over the days.")
@click.option("--every", default="10min", show_default=True, metavar="DURATION",
              help="Time step (30s, 10min, 1h; it must divide a day). Each step is the sun "
                   "at its midpoint, counted for its whole duration.")
@click.option("-n", "--directions", default=48, show_default=True,
              type=click.IntRange(4, 3600),
              help="Azimuths 360 k / N whose horizons the steps are interpolated between "
                   "(not with --quality exact).")
@sun_quality_opt
@sun_diameter_opt
@rays_opt
@analytic_opt
@method_opt(("march", "exact", "sweep"))
@click.option("--maxsearch", type=FiniteFloat(min=0, min_open=True), default=None,
              help="Longest shadow ray, cells (default: unlimited, to the raster edge).")
@click.option("--irradiance", is_flag=True, default=False,
              help="Write instead the clear-sky direct (beam) irradiation on each cell's "
                   "slope, W h m-2 per day: each step's lit disc fraction x its DNI "
                   "(pvlib's Ineichen-Perez clear sky) x the cosine of incidence on the "
                   "cell's slope (Horn gradient). No diffuse, reflected light or clouds.")
@click.option("--linke-turbidity", "linke_turbidity", type=FiniteFloat(), default=None,
              metavar="TL",
              help="Linke turbidity of --irradiance's clear sky, 1 (pure dry air) to 10 "
                   "(default 3: temperate lowlands; 2-3 mountains, over 4 cities and the "
                   "tropics).")
@run_opts
@write_opts
@click.pass_context
def sunhours(ctx, dem, output, date, to, every, directions, quality, sun_diameter, rays,
             analytic, method, maxsearch, irradiance, linke_turbidity, zscale, curvature,
             band, workers, tile_size, memory_limit, creation_options, cog, overwrite,
             as_json, verbose, quiet):
    """Hours of direct sun per day on each cell of DEM, into OUTPUT (float32).

    The sun's path over the DEM's centre (NREL SPA with refraction, as
    shade --time) is sampled every --every over the 24 hours centred on local
    mean solar noon; each step adds its duration times the fraction of the
    sun's disc the cell sees (counted rays or --analytic, as shade). Several
    days (--date .. --to) give their mean. --irradiance weighs each step by
    its clear-sky direct irradiance on the cell's slope instead (W h m-2 per
    day).

    \b
    Examples:
      demshade sunhours dem.tif -o june.tif --date 2026-06-21
      demshade sunhours dem.tif -o winter.tif --date 2026-12-01 --to 2026-12-31 --every 20min
      demshade sunhours dem.tif -o s.tif --date 2026-03-20 --quality exact --analytic --json
      demshade sunhours dem.tif -o beam.tif --date 2026-06-21 --irradiance --linke-turbidity 2.5
    """
    from ..sunhours import (
        dates_of,
        irradiance_options,
        parse_step,
        shading_options,
        sun_hours_file,
    )
    from ..writing import guard_outputs, parse_creation_options
    from .base import setup_logging

    setup_logging(ctx, verbose, quiet)
    check_stdout(output, as_json)
    creation = parse_creation_options(creation_options)
    rays = None if analytic else rays
    # option values are usage errors (exit 2), found before the DEM is opened
    dates_of(date, to)
    parse_step(every)
    shading_options(sun_diameter, rays, maxsearch, quality, method, zscale, curvature, tile_size,
                    workers, memory_limit, directions)
    irradiance_options(irradiance, linke_turbidity)
    guard_outputs([(output, "geotiff")], [dem], overwrite)
    progress, close = progress_bar(quiet, "step")

    def on_plan(report):
        if not quiet and not verbose and report.sun:
            click.echo(f"demshade: {report.sun}", err=True)

    try:
        report = sun_hours_file(dem, output, date=date, to=to, every=every,
                                directions=directions, quality=quality,
                                sun_diameter=sun_diameter, rays=rays, maxsearch=maxsearch,
                                method=method, band=band, zscale=zscale, curvature=curvature,
                                tile_size=tile_size, workers=workers,
                                memory_limit=memory_limit, creation_options=creation,
                                overwrite=overwrite, cog=cog, progress=progress,
                                on_plan=on_plan, plan_progress=planning_bar(quiet),
                                irradiance=irradiance, linke_turbidity=linke_turbidity)
    finally:
        close()
    report_lines(report, output, verbose)
    if as_json:
        emit_json(report, {"dem": dem})
