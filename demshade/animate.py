"""Animate the sun: one georeferenced frame per sun position, and GIF/WebP/APNG/MP4.

Frames come from a full rotation of the azimuth (:func:`rotation`), an azimuth
range (:func:`azimuth_range`), or the sun's path over a day
(:func:`sun_path`, NREL SPA via :mod:`demshade.solar`; frames with the sun
below the horizon are dark, not errors). Each frame is a GeoTIFF named in
order (``frame_0001.tif`` ...), written atomically and tagged with what it
shows, so :func:`animate` with ``resume=True`` skips frames that are already
complete and correct.

Work is shared where the physics allows: frames with the same azimuth (other
altitudes) are shaded in one pass over the data, their horizons computed once.
Frames run in parallel, each on a share of the worker threads. With ``directions``
(the CLI's ``--date`` default), every frame is counted against horizons toward that
many azimuths, traced once for all of them by sun hours' machinery
(:class:`_FramePass`): one pass over the data for a whole day.
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import json
import math
import os
import re
import warnings
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from . import horizon_model, provenance, reading, rendering, writing
from .api import shade_file, sun_at
from .engine import GRACE, run_pool
from .errors import DemshadeWarning, InputError, OutputError, UsageError
from .options import (
    BASE_MB,
    DEFAULT_MEMORY_MB,
    Options,
    default_workers,
    human_mb,
    resolve_options,
    suggested_altitude,
    with_lights,
)

#: the tag ``resume`` compares: what a frame shows (its sun, the shading parameters and
#: the imagery), as JSON; every frame also records the provenance of any output
#: (:mod:`demshade.provenance`), which ``resume`` does not compare (so frames written
#: before it was recorded are kept too)
FRAME_TAG = "DEMSHADE_FRAME"
ANIMATION_FORMATS = {"gif": "GIF", "webp": "WEBP", "apng": "PNG"}
#: Most frames one animation may have (a range, a sun path or a rotation).
MAX_FRAMES = 100000
#: Most frames shaded in one pass over the data (frames of one azimuth share it).
LIGHTS_PER_PASS = 32


@dataclass(frozen=True)
class Frame:
    """One frame: the sun's grid azimuth and altitude (degrees) and a caption."""

    azimuth: float
    altitude: float
    label: str


def _range(spec: str, what: str):
    num = r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?"  # a plain number: no nan, no inf
    m = re.fullmatch(rf"\s*({num})\s*:\s*({num})\s*:\s*({num})\s*", str(spec))
    values = [float(x) for x in m.groups()] if m else []
    if not values or not all(math.isfinite(v) and abs(v) < 1e6 for v in values):
        raise UsageError(f"{what} {spec!r}: write START:STOP:STEP in degrees, e.g. 0:360:10")
    a, b, step = values
    if step <= 0:
        raise UsageError(f"{what} {spec!r}: the step must be positive")
    if b < a:
        raise UsageError(f"{what} {spec!r}: STOP must not be below START")
    count = (b - a) / step  # (a step of 1e-320 makes this inf: compare before int())
    if not count < MAX_FRAMES:
        raise UsageError(f"{what} {spec!r}: more than {MAX_FRAMES} frames; use a larger step")
    n = int(math.floor(count + 1e-9)) + 1
    return [a + k * step for k in range(n)]


def rotation(frames: int, altitude: float, start: float = 0.0) -> list[Frame]:
    """``frames`` azimuths evenly around the full circle (no repeated end frame)."""
    if isinstance(frames, bool) or not isinstance(frames, int) or frames < 1:
        raise UsageError(f"frames must be a whole number >= 1, got {frames!r}")
    if frames > MAX_FRAMES:
        raise UsageError(f"--frames {frames} is more than {MAX_FRAMES} frames")
    return [Frame((start + 360.0 * k / frames) % 360.0, altitude,
                  f"azimuth {(start + 360.0 * k / frames) % 360.0:05.1f}")
            for k in range(frames)]


def azimuth_range(spec: str, altitudes) -> list[Frame]:
    """Frames over ``START:STOP:STEP`` azimuths; ``altitudes`` one value or a list of the
    same length (or a ``START:STOP:STEP`` string), broadcast against each other."""
    azs = _range(spec, "--azimuths")
    alts = _range(altitudes, "--altitudes") if isinstance(altitudes, str) else altitudes
    alts = [float(alts)] if isinstance(alts, (int, float)) else list(alts)
    if len(azs) == 1 and len(alts) > 1:
        azs = azs * len(alts)
    if len(alts) == 1:
        alts = alts * len(azs)
    if len(alts) != len(azs):
        raise UsageError(f"{len(azs)} azimuths and {len(alts)} altitudes: give the same number, "
                         "or one of either")
    return [Frame(a % 360.0, e, f"azimuth {a % 360.0:05.1f}  altitude {e:4.1f}")
            for a, e in zip(azs, alts, strict=True)]


def parse_every(text: str) -> dt.timedelta:
    """``"10min"``, ``"30s"``, ``"1h"`` (or a bare number of minutes) to a timedelta."""
    m = re.fullmatch(r"\s*(\d+\.?\d*|\.\d+)\s*(s|sec|min|m|h|hr)?\s*", str(text))
    v = float(m.group(1)) if m else math.nan
    if not (0 < v < 1e6):  # (NaN fails too)
        raise UsageError(f"--every {text!r}: write e.g. 10min, 30s or 1h")
    unit = m.group(2) or "min"
    secs = v * {"s": 1, "sec": 1, "min": 60, "m": 60, "h": 3600, "hr": 3600}[unit]
    return dt.timedelta(seconds=secs)


def parse_tz(text: str | None) -> dt.tzinfo:
    """A UTC offset (``-05:00``, ``+0530``, ``Z``) or an IANA zone name (``America/Denver``)."""
    if text is None or str(text).upper() in ("Z", "UTC"):
        return dt.timezone.utc
    m = re.fullmatch(r"([+-])(\d{1,2}):?(\d{2})?", str(text).strip())
    if m:
        sign = -1 if m.group(1) == "-" else 1
        hours, minutes = int(m.group(2)), int(m.group(3) or 0)
        if minutes >= 60 or hours * 60 + minutes >= 24 * 60:
            raise UsageError(f"--tz {text!r}: a UTC offset is under 24 hours, with minutes "
                             "under 60 (e.g. -05:00, +05:30)")
        return dt.timezone(sign * dt.timedelta(hours=hours, minutes=minutes))
    try:
        from zoneinfo import ZoneInfo
        return ZoneInfo(str(text))
    except Exception:  # noqa: BLE001 - any failure means an unknown zone
        raise UsageError(f"--tz {text!r}: give a UTC offset like -05:00 or a zone name like "
                         "America/Denver") from None


def sun_path(dem_path: str, date: str, start: str, stop: str, every: str, tz=None, *,
             band=None, sun_diameter=0.533, on_count=None) -> list[Frame]:
    """Frames along the sun's path over the DEM's centre on ``date`` (``YYYY-MM-DD``),
    from ``start`` to ``stop`` (``HH:MM`` local to ``tz``, default UTC) every ``every``.
    ``on_count(n)`` is called with the number of frames before the sun is placed for
    each (several ms a frame): a check that may refuse them first."""
    zone = parse_tz(tz)
    try:
        day = dt.date.fromisoformat(str(date))
        t0 = dt.time.fromisoformat(str(start))
        t1 = dt.time.fromisoformat(str(stop))
    except ValueError:
        raise UsageError(f"--date {date!r} --from {start!r} --to {stop!r}: write the date as "
                         "YYYY-MM-DD and times as HH:MM") from None
    a = dt.datetime.combine(day, t0, tzinfo=zone)
    b = dt.datetime.combine(day, t1, tzinfo=zone)
    if b < a:
        raise UsageError(f"--to {stop} is before --from {start}")
    step = parse_every(every)
    times = []
    t = a
    while t <= b + dt.timedelta(microseconds=1):
        times.append(t)
        t += step
        if len(times) > MAX_FRAMES:
            raise UsageError(f"more than {MAX_FRAMES} frames; use a longer --every")
    if on_count is not None:
        on_count(len(times))
    frames = []
    with reading.open_dem(dem_path, band) as dem:
        for t in times:
            az, alt, _ = sun_at(dem, t, sun_diameter)
            frames.append(Frame(az, alt, f"{t.strftime('%Y-%m-%d %H:%M %Z').strip()}  "
                                         f"sun {alt:5.1f} deg"))
    return frames


def frame_paths(frames_dir: str, n: int) -> list[str]:
    width = max(4, len(str(n)))
    return [os.path.join(frames_dir, f"frame_{k + 1:0{width}d}.tif") for k in range(n)]


def _tag(frame: Frame, shading: dict, over) -> str:
    return json.dumps({"azimuth": round(frame.azimuth, 9), "altitude": round(frame.altitude, 9),
                       "shading": shading, "over": over}, sort_keys=True, default=str)


def _complete(path: str, tag: str) -> bool:
    """True when ``path`` is a readable frame made with exactly these parameters."""
    try:
        with reading.open_raster(path, "frame") as ds:
            return ds.tags().get(FRAME_TAG) == tag
    except Exception:  # noqa: BLE001 - unreadable means incomplete
        return False


@provenance.api
def animate(dem: str, frames_dir: str, frames: list[Frame], *, over: str | None = None,
            composite_kwargs: dict | None = None, resume: bool = False, overwrite: bool = False,
            workers: int | None = None, band: int | None = None, dtype: str = "float32",
            creation_options: dict | None = None,
            progress: Callable[[int, int], None] | None = None, options: Options | None = None,
            directions: int | None = None, **shade_kwargs) -> dict:
    """Shade every frame into ``frames_dir``; returns ``{"frames": paths, "skipped": n,
    "passes": n, "unshaded": frame numbers}``: ``unshaded`` lists the frames made now with
    no valid cell in shadow (1-based), and one :class:`DemshadeWarning` says how many.

    ``shade_kwargs`` are :func:`demshade.shade_file`'s shading parameters
    (``sun_diameter``, ``rays``, ``quality``, ``method``, ``lambert``, ...)
    without ``azimuth``/``altitude``, as given: each frame's tag records them (what
    ``resume`` compares). ``options`` is their resolution
    (:func:`~demshade.options.resolve_options` with ``workers``) where the caller has
    already made it (the CLI validates before any work); each pass shades with it and
    its frames' suns. ``over`` multiplies each frame onto an
    imagery raster (the frames are then composites on its grid).
    ``progress(done, total)`` is called after each frame. Each frame records what made
    it (:mod:`demshade.provenance`), its caption and its place in the animation.

    ``directions=N`` makes the frames from horizons toward ``N`` azimuths ``360 k / N``,
    traced once for all the frames by sun hours' machinery (:mod:`demshade.sunhours`:
    each direction only between its floor and ceiling for the suns of all ``frames``,
    made now or kept, and only the directions the frames made now need), each frame's
    rays counted against the horizon interpolated in angle between the two directions
    around its azimuth, exactly as sun hours counts a step (see README, Animate, for the
    error against per-frame passes): a frame's bits do not depend on which others are
    made with it (``resume``). ``None`` (the default) shades each frame exactly, as
    ``shade`` does; the interpolated path takes the horizon methods' presets only
    (``method`` None, ``quality`` default or draft).
    """
    from .composite import check_overlap, check_params

    if not frames:
        raise UsageError("no frames to make")
    for key in ("azimuth", "altitude", "lights", "when"):
        if key in shade_kwargs:
            raise UsageError(f"{key} is set per frame; do not pass it to animate")
    if directions is not None:
        from .horizon_angles import directions_azimuths

        directions_azimuths(directions)
        if shade_kwargs.get("method") is not None or shade_kwargs.get("quality") == "exact":
            raise UsageError("interpolated frames (directions) take the horizon presets: "
                             "no method, quality default or draft; --quality exact shades "
                             "each frame exactly")
    ck = {"resampling": "bilinear", "min_light": 0.0, "gamma": 1.0, **(composite_kwargs or {})}
    check_params(ck["resampling"], ck["min_light"], ck["gamma"])
    # validated once, before any work; each pass replaces the lights (and the workers)
    opts = options if options is not None else resolve_options(**shade_kwargs, workers=workers)
    if os.path.lexists(frames_dir) and not os.path.isdir(frames_dir):
        raise OutputError(f"{frames_dir}: exists and is not a directory; give a frames folder")
    paths = frame_paths(frames_dir, len(frames))
    # the one write guard: no frame is an input or a device, and one that exists is kept
    # (resume: when complete) or redone only with resume or overwrite
    writing.guard_outputs([(p, "frame") for p in paths], [dem, over], overwrite or resume)
    from .grid import cell_sizes
    from .units import resolve_zscale
    with reading.open_dem(dem, band) as d:  # a bad DEM fails here, before any folder is made
        cell_sizes(d.grid)
        # the elevation unit once for every frame (one warning, not one per pass)
        shade_kwargs["zscale"], znote = resolve_zscale(shade_kwargs.get("zscale"),
                                                       d.dataset.units[d.band - 1], d.grid.crs,
                                                       path=dem)
    opts = dataclasses.replace(opts, zscale=shade_kwargs["zscale"])
    if over is not None:
        with reading.open_raster(over, "imagery") as ids, reading.open_raster(dem, "DEM") as dds:
            check_overlap(dds, ids, dem, over, "DEM")  # before any frame is shaded
    os.makedirs(frames_dir, exist_ok=True)
    # (tile size and memory limit change how, not what: a frame made under either is kept)
    shading = {k: v for k, v in sorted(shade_kwargs.items())
               if k not in ("tile_size", "memory_limit")}
    shading["dtype"] = dtype
    if directions is not None:
        shading["interpolated_directions"] = int(directions)
    over_key = None if over is None else {"imagery": os.path.abspath(over), **ck}
    tags = [_tag(f, shading, over_key) for f in frames]

    def frame_tags(k):
        return {FRAME_TAG: tags[k], "DEMSHADE_FRAME_NUMBER": f"{k + 1} of {len(frames)}",
                "DEMSHADE_FRAME_CAPTION": frames[k].label, "DEMSHADE_VERTICAL_UNIT": znote}

    todo = []
    for k, (path, tag) in enumerate(zip(paths, tags, strict=True)):
        if resume and os.path.exists(path) and _complete(path, tag):
            continue
        todo.append(k)
    # frames sharing an azimuth are one pass over the data, up to LIGHTS_PER_PASS of them
    # (each holds an intensity array per tile and an open output)
    groups: dict[float, list[int]] = {}
    for k in todo:
        groups.setdefault(round(frames[k].azimuth, 9), []).append(k)
    jobs = [ks[i:i + LIGHTS_PER_PASS] for ks in groups.values()
            for i in range(0, len(ks), LIGHTS_PER_PASS)]
    workers = workers or default_workers()
    # passes run at once share --memory-limit: as many threads as the costliest pass's
    # tiles fit in it (each pass plans its own tiles within the whole limit)
    if directions is None:
        workers = min(workers, _threads_within(dem, band, frames, jobs, opts))
    parallel = max(1, min(workers, len(jobs)))
    inner = max(1, workers // parallel)

    unshaded = []  # frames made now with no valid cell in shadow: one warning for all

    def count(report, ks):
        unshaded.extend(k for k, n, v in zip(ks, report.cells_in_shadow, report.valid_cells,
                                             strict=True) if v and not n)

    def run(ks):
        lights = [(frames[k].azimuth, frames[k].altitude) for k in ks]
        if over is None:
            count(shade_file(dem, [paths[k] for k in ks], with_lights(opts, lights, inner),
                             band=band, dtype=dtype, creation_options=creation_options,
                             overwrite=True, tags={paths[k]: frame_tags(k) for k in ks},
                             warn_no_shadow=False), ks)
            return ks
        composited(dem, over, ks, paths, frame_tags, frames_dir, creation_options, ck,
                   lambda tmps, tags: count(shade_file(
                       dem, tmps, with_lights(opts, lights, inner), band=band, dtype=dtype,
                       overwrite=True, warn_no_shadow=False, tags=tags), ks))
        return ks

    done = [len(frames) - len(todo)]
    if progress:
        progress(done[0], len(frames))
    if directions is not None and todo:
        passes = _interpolated_frames(dem, frames, todo, paths, frame_tags, opts, shade_kwargs,
                                      directions, band=band, dtype=dtype,
                                      creation_options=creation_options, over=over, ck=ck,
                                      frames_dir=frames_dir, count=count,
                                      progress=None if progress is None else
                                      lambda k: progress(done[0] + k, len(frames)))
        return _result(frames, paths, todo, passes, unshaded)

    def finished(ks, _):
        done[0] += len(ks)
        if progress:
            progress(done[0], len(frames))

    # passes in threads (one at least: this thread only waits, so a signal stops the run at
    # once); a failure or a signal cancels the others (see demshade.engine.run_pool), the
    # outer grace leaving each pass's own run time to notice and remove its files
    # every pass traces one azimuth of many: the proofs pay (horizon_model.RUN_TRACES)
    token = horizon_model.RUN_TRACES.set(len(jobs))
    try:
        run_pool(jobs, run, parallel, finished, name="frame", grace=GRACE + 0.5)
    finally:
        horizon_model.RUN_TRACES.reset(token)
    return _result(frames, paths, todo, len(jobs), unshaded)


def composited(dem: str, over: str, ks: list[int], paths: list[str], frame_tags: Callable,
               frames_dir: str, creation_options, ck: dict, shade: Callable) -> None:
    """Frames ``ks`` multiplied onto ``over``: ``shade(tmps, tags)`` writes their shadows
    into temporary files beside the frames (removed whatever happens), each of which is
    then composited onto the imagery into its frame's path."""
    from .composite import composite_file

    tmps = [writing.new_temp(os.path.join(frames_dir, "frame"), ".tif") for _ in ks]
    try:
        shade(tmps, {tmp: frame_tags(k) for k, tmp in zip(ks, tmps, strict=True)})
        for k, tmp in zip(ks, tmps, strict=True):
            composite_file(tmp, over, paths[k], overwrite=True,
                           creation_options=creation_options, tags=frame_tags(k),
                           shadow_name=f"shadows of {dem} (this frame's sun)", **ck)
    finally:
        for tmp in tmps:
            writing.discard(tmp)


def _result(frames, paths, todo, passes, unshaded) -> dict:
    if unshaded:
        warnings.warn(unshaded_frames_note(frames, sorted(unshaded), len(todo)),
                      DemshadeWarning, stacklevel=3)
    return {"frames": paths, "skipped": len(frames) - len(todo), "passes": passes,
            "unshaded": [k + 1 for k in sorted(unshaded)]}


def _interpolated_frames(dem: str, frames: list[Frame], ks: list[int], paths: list[str],
                         frame_tags: Callable, opts: Options, shade_kwargs: dict,
                         directions: int, *, band, dtype, creation_options, over, ck,
                         frames_dir, count: Callable, progress) -> int:
    """Frames ``ks`` from horizons toward ``directions`` azimuths (see :func:`animate`):
    as many passes over the data as the frames' arrays of a tile need to fit
    ``--memory-limit`` beside the plan (one, but for very many frames of large tiles);
    returns the number of passes. ``count(report, ks)`` receives each pass's cells in
    shadow; ``progress(frames done)`` follows the tiles."""
    batches = [ks]
    # the horizons' floors, ceilings and kinds (and the plan) come from every frame of the
    # command, made or kept: a frame's bits do not depend on which others are made with it
    # (a --resume, or the batches below); only the directions the frames made need are traced
    fp = _FramePass(dem, frames, opts, shade_kwargs, directions, band, dtype)
    per_frame = fp.frame_mb()
    room = opts.memory_mb - fp.plan_mb
    if per_frame * len(ks) > room:
        size = max(1, int(room // per_frame)) if room > 0 else 1
        batches = [ks[i:i + size] for i in range(0, len(ks), size)]
    made = [0]
    for batch in batches:
        fp.ks = batch

        def tick(done, total, batch=batch):
            if progress is not None:
                progress(made[0] + len(batch) * done // max(1, total))

        if over is None:
            count(fp.write([paths[k] for k in batch], creation_options,
                           {paths[k]: frame_tags(k) for k in batch}, tick), batch)
        else:
            composited(dem, over, batch, paths, frame_tags, frames_dir, creation_options, ck,
                       lambda tmps, tags, batch=batch, tick=tick:
                       count(fp.write(tmps, None, tags, tick), batch))
        made[0] += len(batch)
        if progress is not None:
            progress(made[0])
    return len(batches)


class _FramePass:
    """Interpolated frames over the DEM: the plan of sun hours' machinery
    (:func:`demshade.sunhours._builder`) for all the frames' suns as one "day" (their
    floors, ceilings and kinds of trace), and per tile the horizons of the directions that
    the frames :attr:`ks` (those made in a pass over the data) need, then those frames."""

    def __init__(self, dem, frames, opts, shade_kwargs, directions, band, dtype):
        from . import sunhours as sh
        from .grid import cell_sizes
        from .runners import dem_stats

        self.src, self.band, self.dtype, self.opts, self.n = dem, band, dtype, opts, directions
        self.frames = frames
        d = opts.sun.sun_diameter
        path = sh.SunPath([f.azimuth for f in frames], [f.altitude for f in frames], 1.0, 1)
        shading = dict(sun_diameter=d, rays=opts.rays, maxsearch=shade_kwargs.get("maxsearch"),
                       quality=shade_kwargs.get("quality", "default"), method=None,
                       zscale=opts.zscale, curvature=shade_kwargs.get("curvature"),
                       tile_size=shade_kwargs.get("tile_size"), workers=opts.workers,
                       memory_limit=shade_kwargs.get("memory_limit"))
        self.lit = {i: None for i, _ in path.lit_steps(d, opts.rays)[0]}
        with reading.open_dem(dem, band) as grid_dem:
            self.cells = cell_sizes(grid_dem.grid)
            self.shape = grid_dem.grid.shape
            self.stats, self.has_nan = dem_stats(grid_dem, opts.zscale, dem)
            # (each tile holds every direction's horizons at once: not streamed)
            self.plan, compute = sh._builder(path, shading, False, directions, None,
                                             streams=False)(self.shape, self.cells, self.stats)
        self.compute = compute
        steps = compute.days[0][1]
        self.lit = dict(zip(self.lit, (ls for ls, _ in steps), strict=True))
        self.model = compute.model
        self.plan_mb = self.plan.memory_mb
        self.ks = range(len(frames))

    @property
    def ks(self) -> list:
        """The frames (indices into all the frames) that a pass over the data makes."""
        return self._ks

    @ks.setter
    def ks(self, ks):
        from . import sunhours as sh

        self._ks = list(ks)
        lit = [self.lit[k] for k in self._ks if self.lit.get(k) is not None]
        self.only = sh.directions_of(lit, self.n)
        self.lights = with_lights(self.opts, [(self.frames[k].azimuth, self.frames[k].altitude)
                                              for k in self._ks], 1).lights

    def frame_mb(self) -> float:
        """MB each frame holds while the tiles in flight (one per worker) wait to be
        written: its output array (float32 or uint8) of each."""
        cells = max((t.core[1] - t.core[0]) * (t.core[3] - t.core[2]) for t in self.plan.tiles)
        return self.plan.workers * cells * (4 if self.dtype == "float32" else 1) / 2 ** 20

    def tile(self, z, tile):
        """Every frame of the tile: ``(arrays as written, [(in shadow, valid)])``."""
        from concurrent.futures import ThreadPoolExecutor

        from . import sunhours as sh
        from .engine import checker
        from .runners import count_shadow

        r0, r1, c0, c1 = tile.core_in_read
        hole = np.isnan(z[r0:r1, c0:c1])
        traces, days = self.compute.passes[0]
        (_, shared), = self.compute.horizons(z, tile, traces, days, [], self.only)
        encode = writing.to_uint8 if self.dtype == "uint8" else None
        lambert = self.opts.lambert
        check = checker()

        def frame(i):
            check()
            ls = self.lit.get(i)
            if ls is None:  # dark: as shade's
                one = np.zeros(hole.shape, dtype=np.float32)
                one[hole] = np.nan
                part = one
            elif ls.groups[0] is not None:  # counted rays, as sun hours counts a step
                lit = sh.lit_rays(shared, ls) / ls.rays
                part = lit.astype(np.float32)
                part[hole] = np.nan
                if lambert:
                    lit *= self.model(ls, shared).incidence(z, tile, ls.lights[0].sun)
                    one = lit.astype(np.float32)
                    one[hole] = np.nan
                else:
                    one = part
            else:  # the analytic disc against the interpolated horizons (sun hours' too)
                model = dataclasses.replace(self.model(ls, shared), lambert=lambert)
                parts = []
                one = model.shade_tile_each(z, tile, parts)[0]
                part = parts[0]
            counts = [0, 0]
            count_shadow(counts, part, encode)
            if encode is not None:
                one = encode(one)
            elif self.nodata is not None and not math.isnan(self.nodata):
                one = np.where(np.isnan(one), np.float32(self.nodata), one)
            return one, counts

        inner = self.plan.inner
        if inner > 1 and len(self.ks) > 1:
            with ThreadPoolExecutor(inner) as pool:
                done = list(pool.map(frame, self.ks))
        else:
            done = [frame(i) for i in self.ks]
        return [a for a, _ in done], [c for _, c in done]

    def write(self, outs: list, creation_options, tags: dict, progress) -> object:
        """Write the frames into ``outs`` (atomically, each with its provenance and
        ``tags``); returns their counts as a report does (``cells_in_shadow``,
        ``valid_cells``)."""
        import contextlib
        import types

        from . import provenance
        from .api import _metadata
        from .engine import run_tiles
        from .units import resolve_zscale

        with reading.bounded_cache(), reading.open_dem(self.src, self.band) as dem:
            grid = dem.grid
            writing.check_creation(writing.output_profile(grid, self.dtype, None,
                                                          creation_options), None, str(outs[0]))
            _, znote = resolve_zscale(self.opts.zscale, dem.dataset.units[dem.band - 1],
                                      grid.crs, path=self.src)
            self.nodata, _ = writing.output_nodata(self.dtype, grid.nodata, any(self.has_nan))
            n = self.n

            def product(record, dtype):
                record.add("horizons", f"interpolated between {n} directions (360 k / {n} "
                           "deg), traced once for every frame of the pass (demshade.sunhours)")
                return provenance.shade_band(dtype, 1, self.opts.lambert)

            opts = dataclasses.replace(self.opts, lights=self.lights)
            metas = _metadata(outs, True, opts, self.plan, self.opts.zscale, znote, self.dtype,
                              None, product, tags)
            profile = writing.output_profile(dem.native, self.dtype, self.nodata,
                                             creation_options)
            orient = dem.orientation
            counts = [[0, 0] for _ in outs]
            with contextlib.ExitStack() as stack:
                sinks = [stack.enter_context(writing.AtomicRaster(
                    d, profile, tags=metas[d], overwrite=True)) for d in outs]

                def write(tile, result):
                    datas, tile_counts = result
                    for sink, data, c, tc in zip(sinks, datas, counts, tile_counts,
                                                 strict=True):
                        c[0] += tc[0]
                        c[1] += tc[1]
                        sink.write(orient.window(tile.core), orient.flip(data))

                run_tiles(self.plan.tiles, lambda t: dem.read(t.read, self.opts.zscale),
                          self.tile, write, self.plan.workers, progress)
        return types.SimpleNamespace(cells_in_shadow=[c[0] for c in counts],
                                     valid_cells=[c[1] for c in counts])


def unshaded_frames_note(frames: list[Frame], ks: list[int], made: int) -> str:
    """The one line for frames ``ks`` (0-based) of ``made`` that have no cell in shadow."""
    alts = sorted({round(frames[k].altitude, 2) for k in ks})
    which = ", ".join(str(k + 1) for k in ks[:5]) + (", ..." if len(ks) > 5 else "")
    span = f"{alts[0]:g}" if len(alts) == 1 else f"{alts[0]:g}..{alts[-1]:g}"
    note = (f"{len(ks)} of {made} frames have no shadow (frame{'s' if len(ks) > 1 else ''} "
            f"{which}; sun altitude {span} deg)")
    if len({f.altitude for f in frames}) == 1:  # a rotation: one altitude for all
        return note + f"; try a lower --altitude, e.g. {suggested_altitude(alts[0]):g}"
    return note + "; a lower sun casts shadows"


def _threads_within(dem: str, band: int | None, frames: list[Frame], jobs: list,
                    opts: Options) -> int:
    """How many tiles may be shaded at once, over all passes, within ``--memory-limit``.

    One pass is planned (no shading) for the worst case of these frames: the lowest sun
    that lights anything, from a diagonal azimuth (halos on two sides), with as many
    lights as the largest pass, on one worker: what one tile in flight costs.
    """
    budget = opts.memory_mb
    d = opts.sun.sun_diameter
    lit = [f.altitude for ks in jobs for f in (frames[k] for k in ks)
           if f.altitude + 0.5 * d > 0]
    if not jobs or not lit:
        return 1 << 30  # nothing lit: no halos, no plan to bound
    low = max(min(lit), -90.0)
    worst = max(len(ks) for ks in jobs)
    one = shade_file(dem, None, with_lights(opts, [(45.0, low)] * worst, 1), dry_run=True,
                     band=band)
    per = max(1.0, one.memory_mb - BASE_MB)
    return max(1, int((budget - BASE_MB) // per))


# -- assembling an animation ---------------------------------------------------------
def frame_image(path: str, size: int | None = None, stretch=None):
    """A frame GeoTIFF as an 8-bit pillow image (grey shadows, or the composite's colours),
    its longest side at most ``size`` px."""
    with reading.open_raster(path, "frame") as ds:
        if ds.count == 1:
            img = rendering.grey_image(reading.intensity_of(ds))
        else:
            bands = rendering.colour_bands(ds.colorinterp)
            img = rendering.to_image(*reading.read_bands(ds, [b + 1 for b in bands]),
                                     ds.dtypes[0], stretch)
    return rendering.fit(img, size)


def image_stretch(path: str):
    """The 2..98 % stretch of a frame's colour bands, to show every frame alike."""
    with reading.open_raster(path, "frame") as ds:
        data, valid = reading.read_bands(ds, [b + 1 for b in rendering.colour_bands(ds.colorinterp)],
                                         north_up=False)
        return rendering.band_stretch(data.astype(np.float64), valid)


def animation_kind(dst: str, kind: str | None = None) -> str:
    """The animation kind of ``dst`` (``gif``, ``webp``, ``apng``, ``mp4``; default from the
    extension), checked before any frame is made: the extension must name it
    (:data:`demshade.writing.KINDS`) and MP4 needs its optional extra."""
    ext = os.path.splitext(dst)[1].lower().lstrip(".")
    kind = kind or {"png": "apng"}.get(ext, ext)
    if kind not in (*ANIMATION_FORMATS, "mp4"):
        raise OutputError(f"{dst}: unknown animation type {kind!r}; use .gif, .webp, .png "
                          "(APNG) or .mp4")
    if os.path.splitext(dst)[1].lower() not in writing.KINDS[kind][0]:
        raise OutputError(f"{dst}: {writing.KINDS[kind][2]}")
    if kind == "mp4":
        try:
            import imageio.v3 as iio  # noqa: F401
            import imageio_ffmpeg  # noqa: F401
        except ImportError:
            raise InputError("MP4 output needs the optional video extra: pip install "
                             "'demshade[video]' (imageio with ffmpeg), or use --gif/--webp") \
                from None
    return kind


#: Bytes per pixel of each frame held while one animation is assembled, over the frame
#: image's own (pillow: 1 for grey, 4 for RGB): pillow keeps a palette (GIF, WebP) or a
#: full copy (APNG, None) of every frame; MP4 adds an RGB array per frame, its padded
#: copy and their stack. Measured on rmnp's frames: grey GIF 2.6, RGB GIF 4.8, RGB MP4
#: 13.7 bytes per pixel in all.
ASSEMBLY_BYTES = {"gif": 1, "webp": 1, "apng": None, "mp4": 9}


def animation_mb(raster: str, frames: int, size: int, kinds) -> tuple[float, tuple[int, int]]:
    """MB an animation of ``frames`` frames of ``raster`` (the DEM, or the imagery with
    ``--over``) holds while it is assembled, and the frame size in pixels.

    Every frame image is in memory at once (:func:`write_animation`): the longest side
    is ``size`` px (never enlarged), 1 channel for shadows, 3 for colour imagery, plus
    what the encoder keeps per frame (:data:`ASSEMBLY_BYTES`), with a quarter more for
    what that leaves out; one frame is read at full resolution at a time; each frame's
    path, tag and caption take about 2 KB; the encoders' modules about 32 MB.
    """
    with reading.open_raster(raster, "raster") as ds:
        w, h = ds.width, ds.height
        colour = ds.count > 1 and len(rendering.colour_bands(ds.colorinterp)) == 3
    k = min(1.0, size / max(w, h)) if size else 1.0
    pw, ph = max(1, round(w * k)), max(1, round(h * k))
    ch = 4 if colour else 1  # pillow holds RGB as 4 bytes a pixel
    per_px = max(ch + (ch if ASSEMBLY_BYTES[kind] is None else ASSEMBLY_BYTES[kind])
                 for kind in kinds)
    total = frames * (1.25 * pw * ph * per_px + 2048) + 16.0 * w * h
    return total / 2 ** 20 + 32.0, (pw, ph)


def check_animation_memory(raster: str, frames: int, size: int, kinds, *, memory_limit=None):
    """Refuse, before any frame is made, an animation that cannot be assembled within
    ``memory_limit`` MB (default :data:`~demshade.options.DEFAULT_MEMORY_MB`)."""
    limit = DEFAULT_MEMORY_MB if memory_limit is None else memory_limit
    kinds = list(kinds)
    if not kinds:
        return
    mb, (pw, ph) = animation_mb(raster, frames, size, kinds)
    if BASE_MB + mb > limit:
        raise InputError(f"{frames} frames of {pw} x {ph} px need about {human_mb(mb)} in memory "
                         f"to assemble the {'/'.join(kinds)}, over --memory-limit {limit:g} MB; "
                         "make fewer frames (--frames, a larger --azimuths/--altitudes step, "
                         "a longer --every) or a smaller --size, or raise --memory-limit")


def write_animation(dst: str, paths: list[str], frames: list[Frame], *, fps=12.0, size=800,
                    label=False, kind=None, overwrite=True):
    """Assemble frame GeoTIFFs into ``dst``: GIF, WebP or APNG (pillow), or MP4.

    ``kind`` is one of ``gif``, ``webp``, ``apng``, ``mp4`` (default: from the
    extension, which must name it). MP4 needs the optional extra ``demshade[video]``
    (imageio with ffmpeg). Written to a temporary file and published
    (``overwrite=False``: never over a file that appeared meanwhile).
    """
    kind = animation_kind(dst, kind)
    if isinstance(fps, bool) or not isinstance(fps, (int, float, np.integer, np.floating)) \
            or not (math.isfinite(fps) and fps > 0):
        raise UsageError(f"fps must be a positive, finite number, got {fps!r}")
    writing.guard_outputs([(dst, kind)], paths, overwrite=overwrite)
    stretch = image_stretch(paths[0]) if paths else None
    imgs = []
    for path, frame in zip(paths, frames, strict=True):
        img = frame_image(path, size, stretch)
        if label:
            img = rendering.label(img, frame.label)
        imgs.append(img)
    if kind != "mp4":
        writing.save_image(dst, imgs[0], "animation", overwrite, format=ANIMATION_FORMATS[kind],
                           save_all=True, append_images=imgs[1:],
                           duration=int(round(1000.0 / fps)), loop=0)
        return
    with writing.atomic_file(dst, "animation", suffix=".part.mp4", overwrite=overwrite) as tmp:
        import imageio.v3 as iio
        arrs = [np.asarray(im.convert("RGB")) for im in imgs]
        h, w = arrs[0].shape[:2]
        # H.264 wants sizes in 16-pixel macro blocks: pad with the edge, do not rescale
        arrs = [np.pad(a, ((0, -h % 16), (0, -w % 16), (0, 0)), mode="edge") for a in arrs]
        iio.imwrite(tmp, np.stack(arrs), extension=".mp4", fps=fps, codec="libx264",
                    macro_block_size=1)
