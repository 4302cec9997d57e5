"""``demshade animate``: frames of a moving sun, and GIF/WebP/APNG/MP4 from them."""

import sys

import click

from ..defaults import DEFAULT_ALTITUDE
from .base import Command
from .options import (
    FiniteFloat,
    analytic_opt,
    band_opt,
    composite_opts,
    creation_opt,
    curvature_opt,
    dtype_opt,
    lambert_opt,
    memory_opt,
    method_opt,
    quality_option,
    quiet_opt,
    rays_opt,
    sun_diameter_opt,
    verbose_opt,
    workers_opt,
    zscale_opt,
)


@click.command(cls=Command, short_help="Frames of a rotating sun or the sun's path; GIF/WebP/APNG/MP4.")
@click.argument("dem", type=click.Path(dir_okay=True, allow_dash=True))
@click.option("-o", "--output", "frames_dir", required=True, type=click.Path(),
              help="Folder for the frame GeoTIFFs (frame_0001.tif, ...); created if missing.")
@click.option("--frames", default=None, type=click.IntRange(1),
              help="Frames in a full rotation of the azimuth (default 144).")
@click.option("-e", "--altitude", default=DEFAULT_ALTITUDE, show_default=True,
              type=FiniteFloat(-90, 90), help="Sun altitude for a rotation, degrees.")
@click.option("--azimuths", default=None, metavar="START:STOP:STEP",
              help="Azimuths instead of a full rotation, e.g. 270:360:5 (degrees).")
@click.option("--altitudes", default=None, metavar="START:STOP:STEP",
              help="Altitudes, with --azimuths (one azimuth and many altitudes share one "
                   "pass over the data).")
@click.option("--date", default=None, metavar="YYYY-MM-DD",
              help="Follow the sun's path over the DEM's centre on this day.")
@click.option("--from", "start", default="05:00", show_default=True, metavar="HH:MM",
              help="With --date: first frame's time.")
@click.option("--to", "stop", default="21:00", show_default=True, metavar="HH:MM",
              help="With --date: last frame's time.")
@click.option("--every", default="10min", show_default=True,
              help="With --date: time between frames (30s, 10min, 1h).")
@click.option("--tz", default=None, metavar="OFFSET|ZONE",
              help="With --date: time zone of --from/--to, -05:00 or America/Denver "
                   "(default UTC).")
@click.option("-n", "--directions", default=None, type=click.IntRange(4, 3600),
              help="With --date: horizons toward N azimuths 360 k / N, traced once for all "
                   "frames, each frame counted against them interpolated (default 48; see "
                   "README, Animate, for the error). --quality exact shades each frame "
                   "exactly instead.")
@click.option("--gif", type=click.Path(), default=None,
              help="Also assemble an animated GIF.")
@click.option("--webp", type=click.Path(), default=None,
              help="Also assemble an animated WebP.")
@click.option("--apng", type=click.Path(), default=None,
              help="Also assemble an animated PNG.")
@click.option("--mp4", type=click.Path(), default=None,
              help="Also assemble an MP4 (needs the extra demshade[video]).")
@click.option("--fps", default=12.0, show_default=True, type=FiniteFloat(min=0.1),
              help="Frames per second of the animation.")
@click.option("--size", default=800, show_default=True, type=click.IntRange(16),
              help="Longest side of the animation, pixels.")
@click.option("--label", is_flag=True, help="Write the azimuth or time on each frame.")
@click.option("--over", "over", type=click.Path(dir_okay=True), default=None,
              metavar="IMAGERY", help="Multiply each frame onto this imagery.")
@composite_opts
@sun_diameter_opt
@rays_opt
@analytic_opt
@quality_option("default = the exact trace (it traces only what the scene needs), draft = a "
                "one-pass sweep where that is cheaper; with --date, default and draft take "
                "interpolated horizons (--directions) and exact shades each frame exactly")
@method_opt()
@lambert_opt
@zscale_opt
@curvature_opt
@band_opt
@workers_opt
@memory_opt
@dtype_opt("uint8", "frame")
@creation_opt
@click.option("--resume", is_flag=True, help="Keep frames already complete with these "
              "parameters; make the rest.")
@click.option("--overwrite", is_flag=True, help="Redo frames that exist.")
@verbose_opt
@quiet_opt
@click.pass_context
def animate(ctx, dem, frames_dir, frames, altitude, azimuths, altitudes, date, start, stop, every,
            tz, directions, gif, webp, apng, mp4, fps, size, label, over, resampling, stretch, min_light,
            gamma, sun_diameter, rays, analytic, quality, method, lambert, zscale, curvature,
            band, workers, memory_limit, dtype, creation_options, resume, overwrite, verbose,
            quiet):
    """Shade DEM under a moving sun: one georeferenced frame per position.

    A full rotation of the azimuth at one altitude (the default: 144 frames
    at 20 deg), an azimuth range, or the sun's real path over a day. Frames
    with the same azimuth share one pass; frames run in parallel; each
    frame is written atomically, so --resume after an interruption only
    makes what is missing. A --date animation traces horizons toward
    --directions azimuths once and counts every frame's sun against them
    (as sunhours does); --quality exact shades each frame on its own.

    \b
    Examples:
      demshade animate dem.tif -o frames/ --frames 72 --altitude 15 --gif sun.gif
      demshade animate dem.tif -o frames/ --azimuths 300:300:1 --altitudes 5:60:5 --gif rise.gif
      demshade animate dem.tif -o frames/ --date 2026-06-21 --from 05:00 --to 21:00 \\
          --every 10min --tz America/New_York --label --webp day.webp
      demshade animate dem.tif -o frames/ --over imagery.tif --min-light 0.3 --mp4 sun.mp4
    """
    from .. import animate as anim
    from ..errors import UsageError
    from ..writing import guard_outputs, parse_creation_options
    from .base import setup_logging

    setup_logging(ctx, verbose, quiet)
    src = ctx.get_parameter_source
    default = click.core.ParameterSource.DEFAULT
    modes = [n for n, on in (("--frames", frames is not None), ("--azimuths", azimuths),
                             ("--date", date)) if on]
    if len(modes) > 1:
        raise UsageError(f"{' and '.join(modes)} each choose the frames; give one of them")
    if altitudes and not azimuths:
        raise UsageError("--altitudes goes with --azimuths (e.g. --azimuths 300:300:1)")
    if date is None:
        for name in ("start", "stop", "every", "tz", "directions"):
            if src(name) != default:
                raise UsageError(f"--{'from' if name == 'start' else 'to' if name == 'stop' else name}"
                                 " goes with --date")
    if (azimuths or date) and src("altitude") != default:
        raise UsageError("--altitude is for a rotation; use --altitudes with --azimuths")
    if analytic and method == "reference":
        raise UsageError("--analytic needs --method march, exact or sweep")
    if directions is not None and (quality == "exact" or method is not None):
        raise UsageError(f"--directions interpolates horizons; "
                         f"{'--quality exact' if quality == 'exact' else '--method'} shades "
                         "each frame exactly: give one of them")
    # a day's frames share horizons traced once, unless each frame is asked exactly
    from ..sunhours import SUN_DIRECTIONS
    interpolated = (directions or SUN_DIRECTIONS) if date and quality != "exact" \
        and method is None else None
    creation = parse_creation_options(creation_options)
    from ..options import resolve_options
    shading = dict(sun_diameter=sun_diameter, rays=None if analytic else rays, quality=quality,
                   method=method, lambert=lambert, zscale=zscale, curvature=curvature,
                   memory_limit=memory_limit)
    opts = resolve_options(**shading, workers=workers)  # validated once, before any work
    movies = [(p, kind) for p, kind in ((gif, "gif"), (webp, "webp"), (apng, "apng"),
                                        (mp4, "mp4")) if p]
    guard_outputs(movies, [dem, over], overwrite=resume or overwrite)  # exit 1
    for path, kind in movies:
        anim.animation_kind(path, kind)  # the extension and MP4's extra, before any frame
    if over:
        from ..reading import open_raster
        with open_raster(over, "imagery"):
            pass
    def check_memory(n):
        # every frame image is held while an animation is assembled: refuse before any
        anim.check_animation_memory(over or dem, n, size, [k for _, k in movies],
                                    memory_limit=memory_limit)

    if date:
        spec = anim.sun_path(dem, date, start, stop, every, tz, band=band,
                             sun_diameter=sun_diameter, on_count=check_memory)
    elif azimuths:
        spec = anim.azimuth_range(azimuths, altitudes if altitudes else altitude)
    else:
        spec = anim.rotation(frames or 144, altitude)
    check_memory(len(spec))
    # the one write guard over every file this run writes, before any work (exit 1):
    # the animations, the frames (existing ones are --resume's), never an input
    guard_outputs(movies + [(p, "frame") for p in anim.frame_paths(frames_dir, len(spec))],
                  [dem, over], overwrite=resume or overwrite)

    bar = None
    if not quiet and sys.stderr.isatty():
        from tqdm import tqdm
        bar = tqdm(total=len(spec), unit="frame", file=sys.stderr, leave=False)

    def progress(done, total):
        if bar is not None:
            bar.update(done - bar.n)

    try:
        result = anim.animate(
            dem, frames_dir, spec, over=over, resume=resume, overwrite=overwrite,
            workers=workers, band=band, dtype=dtype, creation_options=creation,
            progress=progress,
            composite_kwargs=dict(resampling=resampling, stretch=stretch, min_light=min_light,
                                  gamma=gamma),
            options=opts, directions=interpolated, **shading)
    finally:
        if bar is not None:
            bar.close()
    if verbose:
        click.echo(f"demshade: {len(spec)} frames in {frames_dir} ({result['skipped']} kept, "
                   f"{result['passes']} passes over the data)", err=True)
    for path, kind in movies:
        anim.write_animation(path, result["frames"], spec, fps=fps, size=size, label=label,
                             kind=kind, overwrite=resume or overwrite)
        if verbose:
            click.echo(f"demshade: wrote {path}", err=True)

