"""``demshade shade``: soft cast shadows of a DEM to a georeferenced GeoTIFF."""

import math
import sys

import click

from ..defaults import DEFAULT_ALTITUDE, DEFAULT_AZIMUTH
from .base import Command
from .options import (
    FINITE,
    FiniteFloat,
    analytic_opt,
    check_stdout,
    cog_opt,
    composite_opts,
    creation_opt,
    dtype_opt,
    emit_json,
    json_opt,
    lambert_opt,
    method_opt,
    overwrite_opt,
    quality_opt,
    quicklook_opt,
    quiet_opt,
    rays_opt,
    run_opts,
    sun_diameter_opt,
    verbose_opt,
)


@click.command(cls=Command, short_help="Cast soft shadows over a DEM.")
@click.argument("dem", type=click.Path(dir_okay=True, allow_dash=True))
@click.option("-o", "--output", "output", default=None, type=click.Path(),
              help="Output GeoTIFF path (- = stdout). Required unless --dry-run.")
@click.option("-a", "--azimuth", default=DEFAULT_AZIMUTH, show_default=True, type=FINITE,
              help="Sun azimuth, degrees clockwise from north (315 = NW light).")
@click.option("-e", "--altitude", default=DEFAULT_ALTITUDE, show_default=True,
              type=FiniteFloat(-90, 90),
              help="Sun altitude above the horizon, degrees (the default is a low sun: at 45 "
                   "most DEMs cast no shadow; see README, The default sun).")
@click.option("--light", "lights", multiple=True, metavar="AZ,ALT[,WEIGHT]",
              help="A light source; repeat for several (output = weighted mean; one horizon "
                   "per distinct azimuth). Replaces --azimuth/--altitude.")
@click.option("--time", "when", default=None, metavar="ISO8601",
              help="Place the sun from date and time at the DEM's centre, e.g. "
                   "2026-06-21T08:00:00-05:00 or ...Z (NREL SPA with refraction; the azimuth "
                   "is turned to grid north). Replaces --azimuth/--altitude.")
@lambert_opt
@sun_diameter_opt
@rays_opt
@analytic_opt
@quality_opt
@method_opt()
@click.option("--maxsearch", type=FiniteFloat(min=0, min_open=True), default=None,
              help="Longest shadow ray, cells (default: unlimited, to the raster edge).")
@click.option("--step", type=FiniteFloat(min=0, min_open=True, max=4), default=None,
              help="March step, cells (reference and march methods). Default: 0.05.")
@run_opts
@click.option("--scheduler", default=None, metavar="ADDRESS",
              help="Run the tiles on a Dask cluster (tcp://host:8786); needs demshade[dask] "
                   "and a DEM path the workers can read.")
@click.option("--dask", "local_dask", is_flag=True,
              help="Run the tiles on a local Dask cluster of --workers processes.")
@dtype_opt()
@quicklook_opt
@click.option("--over", "over", type=click.Path(dir_okay=True), default=None,
              metavar="IMAGERY", help="Multiply the shadows onto this imagery: OUTPUT is then "
              "the composite on the imagery's grid (see demshade composite).")
@composite_opts
@creation_opt
@cog_opt
@overwrite_opt
@click.option("--dry-run", is_flag=True,
              help="Print the plan (tiles, halo per side, reach, estimated memory and time) "
                   "and write nothing.")
@json_opt
@verbose_opt
@quiet_opt
@click.pass_context
def shade(ctx, dem, output, azimuth, altitude, lights, when, lambert, sun_diameter, rays,
          analytic, quality, method, maxsearch, step, zscale, curvature, band, workers, tile_size,
          memory_limit, scheduler, local_dask, dtype, quicklook, over, resampling, stretch, min_light, gamma,
          creation_options, cog, overwrite, dry_run, as_json, verbose, quiet):
    """Cast soft shadows from the sun over DEM and write their intensity to OUTPUT.

    Each cell gets the fraction of the sun's disc it sees (1 = full sun, 0 =
    full shadow), from shadow rays marched over the bilinear surface. The
    output is a float32 GeoTIFF on the DEM's exact grid (CRS, transform,
    nodata). Cell sizes come from the CRS: metres per degree per row for
    geographic DEMs.

    \b
    Examples:
      demshade shade dem.tif -o shadow.tif --quicklook shadow.png
      demshade shade dem.tif -o dawn.tif --azimuth 90 --altitude 5
      demshade shade dem.tif -o five.tif --light 315,30 --light 0,20,0.5 --light 270,45
      demshade shade dem.tif -o s.tif --time 2026-06-21T08:00:00-05:00 --lambert
      demshade shade dem.tif -o s.tif --rays 32 --quality exact --overwrite
      demshade shade dem_ft.tif -o s.tif --zscale 0.3048 --dtype uint8 --co COMPRESS=LZW
      demshade shade dem.tif --over imagery.tif -o shaded.tif --min-light 0.3
      gdal_translate -of GTiff in.vrt /vsistdout/ | demshade shade - -o - | gdalinfo /vsistdin/
    """
    run_shade(ctx, dem, output, azimuth, altitude, lights, when, lambert, sun_diameter, rays,
              analytic, quality, method, maxsearch, step, zscale, curvature, band, workers,
              tile_size, memory_limit, scheduler, local_dask, dtype, quicklook, over,
              resampling, stretch, min_light, gamma, creation_options, cog, overwrite, dry_run,
              as_json, verbose, quiet)


def run_shade(ctx: click.Context, dem, output, azimuth, altitude, lights, when, lambert,
              sun_diameter, rays, analytic, quality, method, maxsearch, step, zscale,
              curvature, band, workers, tile_size, memory_limit, scheduler, local_dask, dtype,
              quicklook, over, resampling, stretch, min_light, gamma, creation_options, cog,
              overwrite, dry_run, as_json, verbose, quiet) -> None:
    """The body of ``demshade shade`` (and of ``demshade plan``, in its own context)."""
    from .. import api
    from ..errors import UsageError
    from ..options import resolve_options
    from ..writing import guard_outputs, parse_creation_options
    from .base import require_stdout, setup_logging

    setup_logging(ctx, verbose, quiet)
    set_sun = [f"--{n}" for n in ("azimuth", "altitude")
               if ctx.get_parameter_source(n) != click.core.ParameterSource.DEFAULT]
    if (lights or when) and set_sun:
        raise UsageError(f"{' and '.join(set_sun)} cannot be combined with "
                         f"{'--light' if lights else '--time'}, which places the sun(s)")
    if lights and when:
        raise UsageError("--light and --time both place the sun; give one of them")
    parsed = [parse_light(text) for text in lights] or None
    kwargs = dict(azimuth=azimuth, altitude=altitude, sun_diameter=sun_diameter,
                  rays=None if analytic else rays, maxsearch=maxsearch, step=step,
                  method=method, quality=quality, zscale=zscale, tile_size=tile_size,
                  workers=workers, curvature=curvature, lights=parsed, lambert=lambert,
                  memory_limit=memory_limit)
    if analytic and method == "reference":
        raise UsageError("--analytic needs --method march, exact or sweep")
    if scheduler and local_dask:
        raise UsageError("--scheduler and --dask both choose a cluster; give one")
    if (scheduler or local_dask) and over:
        raise UsageError("--over runs locally; shade on the cluster, then composite")
    if output is None and not dry_run:
        raise UsageError("missing -o/--output: where to write the shadows (- for stdout)")
    check_stdout(output, as_json, quicklook)
    if cog and over:
        raise UsageError("--cog writes the shadow map; with --over, make a COG of the "
                         "composite with gdal_translate -of COG")
    if when is not None:
        from ..solar import parse_time
        when = parse_time(when)
    opts = resolve_options(**kwargs)  # validated once; --time's sun replaces its light
    creation = parse_creation_options(creation_options)
    # the one write guard over every file this run writes, before any work (exit 1)
    guard_outputs([(output, "composite" if over else "geotiff"), (quicklook, "quicklook")],
                  [dem, over], overwrite)
    if dry_run and not as_json:
        require_stdout("the plan")

    bar = None

    def on_plan(report):
        nonlocal bar
        if report.sun and not quiet and not verbose:
            click.echo(f"demshade: {report.sun}", err=True)
        if verbose:
            o = report.options
            reach = report.reach_m
            click.echo(f"demshade: {report.shape[0]} x {report.shape[1]} cells; {report.cells}",
                       err=True)
            click.echo(f"demshade: sun az {o['azimuth']:g} alt {o['altitude']:g} disc "
                       f"{o['sun_diameter']:g} deg; method {o['method']}, rays {o['rays']}, "
                       f"step {o['step']:g}, maxsearch {o['maxsearch'] or 'unlimited'}", err=True)
            click.echo(f"demshade: reach {_fmt_reach(reach)}; {report.tiles} tiles, largest halo "
                       f"top/bottom/left/right {report.halo_max} cells", err=True)
            from ..kernels import dispatch

            click.echo(f"demshade: {dispatch.status()}", err=True)
            for note in report.notes:
                click.echo(f"demshade: {note}", err=True)
        if not quiet and sys.stderr.isatty():
            from tqdm import tqdm
            bar = tqdm(total=report.tiles, unit="tile", file=sys.stderr, leave=False)

    def progress(done, total):
        if bar is not None:
            bar.update(done - bar.n)

    plan_progress = planning_bar(quiet)
    if dry_run:
        report = api.shade_file(dem, output, opts, band=band, dtype=dtype, overwrite=overwrite,
                                when=when, dry_run=True, plan_progress=plan_progress)
        if as_json:
            emit_json(report, {"dem": dem, "over": over})
        else:
            print_plan(report)
        return
    try:
        if over:
            from ..composite import shade_onto
            if quicklook:
                raise UsageError("--quicklook shows the shadow map; with --over, write the "
                                 "composite as .png instead")
            report = shade_onto(dem, over, output, band=band, dtype=dtype,
                                creation_options=creation, overwrite=overwrite,
                                progress=progress, on_plan=on_plan, when=when,
                                composite_kwargs=dict(resampling=resampling, stretch=stretch,
                                                      min_light=min_light, gamma=gamma),
                                options=opts, plan_progress=plan_progress)
        else:
            report = api.shade_file(dem, output, opts, band=band, dtype=dtype,
                                    creation_options=creation, overwrite=overwrite,
                                    progress=progress, on_plan=on_plan, when=when, cog=cog,
                                    scheduler="local" if local_dask else scheduler,
                                    plan_progress=plan_progress)
    finally:
        if bar is not None:
            bar.close()
    if quicklook:
        from ..reading import read_intensity
        from ..writing import write_quicklook
        write_quicklook(quicklook, read_intensity(output), overwrite=overwrite)
    if verbose:
        shaded = ("" if report.cells_in_shadow is None else
                  f"; {report.cells_in_shadow:,} of {report.valid_cells:,} valid cells in shadow")
        click.echo(f"demshade: wrote {output} in {report.seconds:.2f} s{shaded}", err=True)
    if as_json:
        emit_json(report, {"dem": dem, "over": over})


def progress_bar(quiet: bool, unit: str, **bar):
    """``(progress, close)``: a tqdm bar on stderr when it is a terminal (never with -q);
    ``bar``: more tqdm arguments (desc, delay)."""
    state = {}

    def progress(done, total):
        if quiet or not sys.stderr.isatty():
            return
        if "bar" not in state:
            from tqdm import tqdm
            state["bar"] = tqdm(total=total, unit=unit, file=sys.stderr, leave=False, **bar)
        state["bar"].update(done - state["bar"].n)

    def close():
        if "bar" in state:
            state["bar"].close()

    return progress, close


def planning_bar(quiet: bool):
    """A ``plan_progress(done, total)`` callback: a progress bar on stderr over the
    planning pass's read of the DEM (every cell, on a huge raster minutes), shown only on
    a terminal, without ``-q``, and once the pass has run for half a second."""
    progress, close = progress_bar(quiet, "window", desc="reading the DEM to plan", delay=0.5)

    def plan_progress(done, total):
        progress(done, total)
        if done >= total:
            close()

    return plan_progress


def print_plan(report):
    """The plan, for people, on stdout."""
    o = report.options
    h = report.halo_max
    lights = ", ".join(f"{x['azimuth']:g}/{x['altitude']:g}"
                       + (f" x{x['weight']:g}" if x["weight"] != 1 else "") for x in o["lights"])
    lines = [
        f"raster      {report.shape[0]} x {report.shape[1]} cells; {report.cells}",
        f"sun         azimuth/altitude {lights}; disc {o['sun_diameter']:g} deg; "
        f"rays {o['rays']}",
        f"method      {o['method']}" + (f" (near {o['near']}, passes {o['passes']})"
                                        if o["method"] == "sweep" else ""),
        f"reach       {_fmt_reach(report.reach_m)}",
        f"tiles       {report.tiles} of {report.tile_size} cells; {report.workers} workers",
        f"halo        top {h[0]}, bottom {h[1]}, left {h[2]}, right {h[3]} cells (largest)",
        f"memory      about {report.memory_mb:,.0f} MB peak (limit {o['memory_limit_mb']:,.0f} MB)",
        f"time        about {report.estimated_seconds:,.1f} s (2-core bench machine; "
        "x0.5..x2)",
    ]
    lines += [f"note        {n}" for n in report.notes]
    from .base import echo_out
    echo_out("\n".join(lines), "the plan")


def parse_light(text: str):
    """``"AZ,ALT[,WEIGHT]"`` to a tuple of floats."""
    from ..errors import UsageError

    parts = [p.strip() for p in str(text).split(",")]
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        values = ()
    if len(values) not in (2, 3) or not all(math.isfinite(v) for v in values):
        raise UsageError(f"--light {text!r}: write AZIMUTH,ALTITUDE or AZIMUTH,ALTITUDE,WEIGHT "
                         "as finite numbers, in degrees (e.g. --light 315,30,2)")
    return values


def _fmt_reach(reach):
    if reach is None:
        return "none (sun below the horizon)"
    if math.isinf(reach):
        return "unlimited (sun at the horizon)"
    return f"{reach:,.0f} m"


_NOT_FOR_PLAN = {"output": None, "dry_run": True, "overwrite": False, "quicklook": None,
                 "cog": False, "creation_options": ()}


def _plan(**kwargs):
    # shade's own body, in plan's context (same parameter names and sources)
    return run_shade(click.get_current_context(), **_NOT_FOR_PLAN, **kwargs)


plan = Command(
    "plan", callback=_plan, short_help="Print the plan of a shade run; write nothing.",
    params=[p for p in shade.params if p.name not in _NOT_FOR_PLAN],
    help="""Print what `demshade shade DEM [options]` would do: tiles, halo per side,
    reach, estimated memory and time. Takes the same options as shade; writes nothing.

    \b
    Examples:
      demshade plan dem.tif --altitude 3
      demshade plan big.vrt --memory-limit 800 --json
    """)
