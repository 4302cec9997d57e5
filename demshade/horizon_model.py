"""Horizons: the tangent of the horizon toward an azimuth over a tile's core.

A :class:`HorizonModel` is built once per raster for a set of azimuths (it
precomputes the per-row paths over the *whole* raster, so every tile slices
identical numbers) and answers :meth:`HorizonModel.horizon` tile by tile. Its
method, curvature, near field, reach, floor and threads are fixed when it is
built; so is the choice of trace (made once, in :meth:`HorizonModel.__post_init__`).

Methods
-------
``march``
    One march per cell along the path, ``step`` grid units at a time.
``exact``
    One trace per cell through every bilinear patch on the path, with the
    exact maximum inside each: the ``step -> 0`` limit of ``march``. It runs
    *bounded* (:meth:`HorizonModel._bounded`) where :data:`BOUNDED` is set:
    cells proven lit or dark need no full trace, and traces skip blocks under
    the horizon line (uniform grids only); the answers are the plain trace's
    (``BOUNDED = False``, the oracle).
``sweep``
    The O(n) convex-hull sweep along sun-aligned lines for the far field,
    ``exact`` for the nearest ``near`` rows; unlimited reach only.

The light model (:mod:`demshade.shader`) and the sky view (:mod:`demshade.sky`)
both take their horizons from here.
"""

from __future__ import annotations

import contextvars
import copy
import math
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from .engine import checker, checkpoint
from .errors import InputError
from .kernels.dispatch import (
    exact_horizon,
    exact_horizon_uniform,
    first_patch_under,
    march_horizon,
    max_pyramid,
    sweep_dark,
    sweep_horizon,
    sweep_lit_levels,
)
from .options import DEFAULT_STEP, HORIZON_METHODS, QUALITY
from .paths import band_directions, march_directions, plan_sweep
from .tiling import Tile

#: Run ``exact`` as the bounded trace. ``False`` gives the plain trace of every cell: the
#: oracle that bench/accuracy.py and the tests compare the bounded one with. Read when a
#: :class:`HorizonModel` is built.
BOUNDED = True
#: Runs whose horizons cover fewer cells than this (the raster's cells times
#: :attr:`HorizonModel.traces`) take the plain trace even where :data:`BOUNDED` is set:
#: there the proofs (:func:`first_patch_under`, :func:`sweep_lit_levels`) save at most
#: 0.05 s a run (a single sun over 138,000 cells: 0.05 against 0.10 s; 5 % of a run's
#: fixed cost) and cost about 3.4 s of compiling on a first run (an empty Numba cache);
#: runs of many horizons (sun hours, the horizon command, the sky view) keep them. The
#: answers are the same. Read at each trace (the tests set it to 0 to run the proofs on
#: small rasters).
BOUNDED_MIN_CELLS = 1 << 18
#: Horizons a whole run traces per tile where it runs them as many separate passes (the
#: frames of an animation, one pass per azimuth): counted with :attr:`HorizonModel.traces`
#: for :data:`BOUNDED_MIN_CELLS`. Set around the passes (the run's threads copy it).
RUN_TRACES: contextvars.ContextVar = contextvars.ContextVar("demshade_run_traces", default=0)
_EVERY = np.zeros((0, 0), dtype=np.bool_)  # ``need`` for "every cell"
_PYRAMID_LOCK = threading.Lock()  # one block pyramid per tile, however many threads trace it
#: Widest column margin (each side) that the lit proof takes for paths that bend away from
#: their sweep line (grids whose cell size changes with the row).
MAX_WIDE = 4
_NO_PYRAMID = (np.zeros(1), np.zeros(1, dtype=np.int64), np.zeros(1, dtype=np.int64), 0)
#: Near fields (rows) of the lit proof's levels (:func:`sweep_lit_levels`, one pass): a
#: cell whose far field beyond ``LIT_LEVELS[i]`` rows cannot rise above the lowest ray is
#: traced exactly over those rows only. On rugged terrain most lit cells that the one-row
#: proof leaves are settled within 64 rows (exploradores mirrored to 4000^2, sun 135/20:
#: of the cells left, 41 % within 4 rows, 74 % within 8, 90 % within 16, 95 % within 32,
#: 98 % within 64; a full trace there costs about 3.6 us a cell, a 64-row one 0.5 us).
LIT_LEVELS = np.array([1, 2, 4, 8, 16, 32, 64], dtype=np.int64)
#: Share of a tile's cells left unproven by the lit proof above which the bounded trace
#: runs the dark proof (:func:`sweep_dark`: cells whose horizon clears the ceiling).
DARK_SHARE = 0.04
#: Rows toward the sun (beyond a tile's core) that the dark proof reads.
DARK_ROWS = 64
#: The bounded trace builds the block pyramid (:func:`max_pyramid`, which lets a trace skip
#: blocks under its horizon line) for its full traces only when their cells, times this,
#: reach the read window's: the pyramid costs about 6 ns a window cell, and it saves about
#: 3 us a full trace (exploradores mirrored to 4000^2, 512^2 tiles: at sun 135/20, 630
#: cells a tile are left and the trace is faster without it; at 20/10, 3,900 and 200/5,
#: 8,800, much faster with it). The answers are the same either way.
PYRAMID_PAYS = 512


def sweep_refusal(az: float, stray: float) -> str:
    """The message for a sweep asked for outside its proven range."""
    far = "lines that skip rows" if math.isinf(stray) else f"up to {stray:.3g} cells"
    return (f"the sweep cannot run toward azimuth {az:g} on this grid: its cell size changes "
            f"with the row, and the paths there curve away from the sweep's straight lines "
            f"({far}); use --method exact (the default) or --quality draft, which picks it")


def _oriented_core(g, tile: Tile, shape: tuple) -> tuple:
    """``(ra, rb, ca, cb)``: the tile's core in the oriented read window of ``shape``."""
    r0, r1, c0, c1 = tile.core_in_read
    ra, rb, ca, cb = (c0, c1, r0, r1) if g.transpose else (r0, r1, c0, c1)
    if g.flip:
        ra, rb = shape[0] - rb, shape[0] - ra
    return ra, rb, ca, cb


def _wide(W: float) -> int:
    return max(1, math.ceil(W)) if W > 0 else 1


class FarFields:
    """The sweep's far fields (its horizon over a tile's whole read window, oriented as
    the sweep runs) kept for the other tiles of one run that read the same window, within
    ``budget`` bytes.

    With a low sun the halo of every tile can reach over the whole raster: each tile then
    sweeps the same window again, toward each low-sun direction (sun hours at 2000^2: 60 %
    of a day). A far field depends only on the read window, the azimuth and the model's
    floor, near field, passes and curvature (the key), so a kept one gives the same bits.
    Only ``shared`` read windows (those of two tiles or more) are kept. Pickled (Dask), it
    arrives empty."""

    def __init__(self, budget: float, shared):
        self.budget = float(budget)
        self.shared = frozenset(tuple(r) for r in shared)
        self.kept: dict = {}
        self.used = 0
        self._lock = threading.Lock()  # tiles run on threads

    def key(self, tile: Tile, az: float, model) -> tuple | None:
        read = tuple(tile.read)
        if read not in self.shared or self.budget <= 0:
            return None
        return read, float(az), model.tan_low, model.near, model.passes, model.curv

    def get(self, key):
        return self.kept.get(key)

    def put(self, key, far: np.ndarray) -> None:
        with self._lock:
            if key in self.kept or self.used + far.nbytes > self.budget:
                return  # (two tiles racing for one key: the second is dropped, the same bits)
            self.kept[key] = far
            self.used += far.nbytes

    def __reduce__(self):
        return FarFields, (self.budget, self.shared)


@dataclass(frozen=True, eq=False)
class HorizonModel:
    """Horizon tangents per azimuth over tile cores of one raster.

    Parameters
    ----------
    dx_row, dy_row : float64[rows]
        Ground cell sizes, metres, of every raster row.
    ncols : int
        Raster columns.
    zmax : float
        Highest elevation in the raster, metres.
    method : str
        One of :data:`~demshade.options.HORIZON_METHODS`.
    azimuths : tuple of float
        The azimuths whose geometry is prepared (:meth:`horizon` takes only these).
    tan_low : float
        The floor: tangent of the lowest horizon of interest. Horizons below it are
        reported as it (the lowest altitude that lights a cell; the sky view's 0).
    step : float
        March step in grid units (``march``).
    maxsearch : float
        Longest path in grid units (``inf`` = unlimited).
    near : int
        Rows next to each cell traced exactly by the ``sweep``.
    passes : int
        Sweep passes, each with its lines shifted by ``1 / passes`` column.
    curv : float
        Earth curvature and refraction coefficient, 1/m: the surface at ground
        distance ``s`` is lowered by ``curv * s**2`` (0 = flat Earth).
    inner : int
        Threads for one tile's own work (when there are fewer tiles than
        workers); results do not depend on it.
    sweep_fallback : bool
        The sweep hands azimuths outside its proven range (:attr:`sweep_outside`) to
        the exact trace (the sky view's default); otherwise :meth:`horizon` refuses them
        (and planning refuses them before any work).
    traces : int
        Horizons the run traces over each tile (0 = one per azimuth here); a model
        derived by :func:`dataclasses.replace` keeps its template's (sun hours'
        per-direction models: every direction of the run). With the raster's cells it
        sets whether small runs skip the proofs (:data:`BOUNDED_MIN_CELLS`).

    Fixed when built: ``bounded`` (the exact method runs as the bounded trace:
    :data:`BOUNDED` then), ``uniform`` (every row has the same cell size: the
    trace that skips blocks), :attr:`kind` (the trace that runs), and every
    azimuth's paths and sweep lines.
    """

    dx_row: np.ndarray
    dy_row: np.ndarray
    ncols: int
    zmax: float
    method: str
    azimuths: tuple
    tan_low: float
    step: float = DEFAULT_STEP
    maxsearch: float = math.inf
    near: int = QUALITY["default"]["near"]
    passes: int = QUALITY["default"]["passes"]
    curv: float = 0.0
    inner: int = 1
    sweep_fallback: bool = False
    traces: int = 0
    bounded: bool = field(init=False)
    uniform: bool = field(init=False)

    def __post_init__(self):
        if self.method not in HORIZON_METHODS:
            raise ValueError(f"not a horizon method: {self.method!r}")
        dx, dy = self.dx_row, self.dy_row
        azs = tuple(self.azimuths)
        put = object.__setattr__  # frozen: every field is fixed here, once
        put(self, "azimuths", azs)
        put(self, "traces", int(self.traces) or len(azs))
        put(self, "uniform", bool(np.all(dx == dx[0]) and np.all(dy == dy[0])))
        put(self, "bounded", BOUNDED and self.method == "exact")
        # per row (the proofs' bounds) and per band (the paths themselves)
        put(self, "_dirs", {az: march_directions(dx, dy, az) for az in azs})
        put(self, "_bands", {az: band_directions(dx, dy, az) for az in azs})
        put(self, "_sweeps", {az: plan_sweep(dx, dy, az, self.ncols) for az in azs}
            if self.method in ("sweep", "exact") else {})
        # the one choice among the traces (a function: :meth:`with_inner` copies the model)
        cls = type(self)
        trace = {"march": cls._march, "sweep": cls._sweep,
                 "exact": cls._bounded if self.bounded else cls._plain}[self.method]
        put(self, "_trace", trace)

    def _copy(self, **fields) -> HorizonModel:
        """This model with ``fields`` changed that are read only when a horizon is traced:
        the geometry (directions, sweeps, the choice of trace) is shared, not rebuilt."""
        other = copy.copy(self)
        for name, value in fields.items():
            object.__setattr__(other, name, value)
        return other

    def with_inner(self, inner: int) -> HorizonModel:
        """This model with ``inner`` threads per tile (the geometry is shared, not rebuilt)."""
        return self._copy(inner=int(inner))

    def with_floor(self, tan_low: float) -> HorizonModel:
        """This model with another floor (a tangent; the geometry is shared, not rebuilt)."""
        return self._copy(tan_low=float(tan_low))

    @property
    def kind(self) -> str:
        """What runs: ``"march"``, ``"sweep"``, ``"bounded"`` or ``"exact"`` (the plain trace)."""
        return "bounded" if self.bounded else self.method

    @property
    def sweep_outside(self) -> dict:
        """For the sweep: ``{azimuth: stray}`` of the azimuths outside its proven range.

        The sweep's guarantees need lines that follow the paths
        (:attr:`demshade.paths.SweepGeometry.exact`): every azimuth on uniform grids
        and north-south dominant ones on any grid; on grids whose cell size changes
        with the row, east-west lines are straight while the paths curve away from
        them by ``stray`` cells.
        """
        if self.method != "sweep":
            return {}
        return {az: g.stray for az, g in self._sweeps.items() if not g.exact}

    def directions(self, az: float) -> tuple:
        """Per-row ``(vr, vc, mg)`` directions toward ``az`` over the whole raster."""
        return self._dirs[az]

    def horizon(self, z: np.ndarray, tile: Tile, az: float, ceil: float = math.inf,
                pyramid: list | None = None, far: FarFields | None = None) -> np.ndarray:
        """Tangent of the horizon toward ``az`` over the tile's core (float64).

        ``z`` is the tile's read window (metres, NaN = nodata); NaN cells give NaN
        (or the floor, for ``march``). Horizons below :attr:`tan_low` are reported
        as it; those above ``ceil`` (a tangent) may be reported as any value above
        it (traces stop there). ``pyramid`` is a list that holds :func:`max_pyramid`
        of ``z`` once a trace needs it (shared between azimuths of one tile). ``far``
        (:class:`FarFields`) lets the sweep keep its far field over the read window for
        the run's other tiles with the same read window.
        """
        if pyramid is None:
            pyramid = []
        r0, r1, c0, c1 = tile.core_in_read
        out = np.empty((r1 - r0, c1 - c0))
        rr = slice(tile.read[0], tile.read[1])
        band = tuple(a[rr] for a in self._bands[az])  # the paths' own directions
        res = self._trace(self, z, tile, az, band, out, ceil, pyramid, far)
        return out if res is None else res

    # -- the traces (one is chosen when the model is built) ---------------------------
    def _march(self, z, tile, az, band, out, ceil, pyramid, far=None):
        r0, r1, c0, c1 = tile.core_in_read
        march_horizon(z, *band, self.step, self.maxsearch, self.zmax, self.curv,
                      self.tan_low, r0, r1, c0, c1, out)

    def _plain(self, z, tile, az, band, out, ceil, pyramid, far=None):
        self._exact(z, band, self.maxsearch, tile, out, ceil, pyramid)

    def _sweep(self, z, tile, az, band, out, ceil, pyramid, far=None):
        r0, r1, c0, c1 = tile.core_in_read
        rr = slice(tile.read[0], tile.read[1])
        vr, vc, _ = (a[rr] for a in self._dirs[az])
        g = self._sweeps[az]
        if not g.exact:
            if not self.sweep_fallback:
                raise InputError(sweep_refusal(az, g.stray))
            # outside the sweep's range: the exact trace (the plain one on such grids)
            self._exact(z, band, self.maxsearch, tile, out, ceil, pyramid)
            return None
        # the far field covers the whole read window: another tile of the run with the same
        # read window (a low sun's halo over the whole raster) may have swept it already
        key = far.key(tile, az, self) if far is not None else None
        full = far.get(key) if key is not None else None
        if full is None:
            full = self._far_field(z, tile, g)
            if key is not None:
                far.put(key, full)
        # near field: exact over the first ``near`` rows (columns) toward the sun, from the
        # far field's horizon (a trace keeps the largest value it meets, so starting there
        # gives the maximum of the two; it skips patches under that line), and only where
        # the far field leaves the horizon at or under the ceiling (over it, every light is
        # hidden whatever the near field holds); NaN cells stay NaN
        ra, rb, ca, cb = _oriented_core(g, tile, full.shape)
        out[...] = g.unorient(full[ra:rb, ca:cb])
        need = out <= ceil
        if need.any():
            v = np.abs(vc if g.transpose else vr)
            self._exact(z, band, self.near / max(float(v.min()), 1e-12), tile, out, ceil,
                        None, need)
        return None

    def _far_field(self, z, tile, g) -> np.ndarray:
        """The sweep's far field over the tile's whole read window, in the sweep's
        orientation (:meth:`~demshade.paths.SweepGeometry.orient`): the horizon from every
        line sample ``near`` rows (columns) or more away."""
        rr = slice(tile.read[0], tile.read[1])
        orr = g.oriented_rows(slice(tile.read[0], tile.read[1]),
                              slice(tile.read[2], tile.read[3]), (self.dx_row.size, self.ncols))
        zo = np.ascontiguousarray(g.orient(z))
        ell = g.ell[rr] if g.per_line else g.ell
        D = g.D[orr]
        best = None
        pool = ThreadPoolExecutor(self.inner) if self.inner > 1 else None
        try:
            for k in range(self.passes):
                checkpoint()
                # each pass shifts the lines by k / passes of a column; every pass gives
                # true samples of each cell's own profile, so their maximum is too
                F = g.Fi[orr] + (g.Ff[orr] + k / self.passes)
                Fi = np.floor(F).astype(np.int64)
                Ff = F - Fi

                def part(p, Fi=Fi, Ff=Ff):
                    out_p = np.empty_like(zo)
                    sweep_horizon(zo, Fi, Ff, D, ell, g.per_line, self.tan_low, self.near,
                                  self.curv, self.passes < 2, p, self.inner, out_p)
                    return out_p

                parts = [part(0)] if pool is None else list(pool.map(part, range(self.inner)))
                for ho in parts:
                    best = ho if best is None else np.maximum(best, ho, out=best)
        finally:
            if pool is not None:
                pool.shutdown()
        return best

    def _bounded(self, z, tile, az, band, out, ceil, pyramid, far=None):
        """The exact horizon, traced only where the answer is not already certain.

        The nearest row toward the sun is traced exactly for every cell (most need
        no trace: :func:`first_patch_under` bounds it by the first patch's slopes);
        :func:`sweep_lit_levels` then proves, in one O(1)-per-cell pass, that nothing
        beyond the first row can rise above the lowest ray for most lit cells, and a
        near field above ``ceil`` already hides every light. Cells whose far field is
        proven only beyond ``LIT_LEVELS[i]`` rows (rough terrain, where the one-row
        proof is loose) are traced exactly over those rows, no further; the dark proof
        (:meth:`_dark`) settles cells whose horizon clears ``ceil`` nearby. Only the
        remaining cells get the full trace (which starts from their near-field
        horizon). Every answer is the exact trace's: only the work
        differs. Below :data:`BOUNDED_MIN_CELLS` cells (times :attr:`traces`) the plain
        trace runs instead.
        """
        traces = max(self.traces, RUN_TRACES.get())
        if self.dx_row.size * self.ncols * traces < BOUNDED_MIN_CELLS:
            return self._plain(z, tile, az, band, out, ceil, pyramid)
        r0, r1, c0, c1 = tile.core_in_read
        rr = slice(tile.read[0], tile.read[1])
        vr, vc, mg = (a[rr] for a in self._dirs[az])
        g = self._sweeps[az]
        v = max(float(np.abs(vc if g.transpose else vr).min()), 1e-12)
        # the first row: most cells' first patch slopes less than the lowest ray (no trace)
        easy = np.empty(out.shape, dtype=np.bool_)
        first_patch_under(z, vr, vc, mg, self.tan_low, g.transpose, r0, r1, c0, c1, easy)
        out[...] = self.tan_low
        out[np.isnan(z[r0:r1, c0:c1])] = np.nan
        if not easy.all():
            self._exact(z, band, min(self.maxsearch, 1.0 / v), tile, out, ceil, None,
                        ~easy)
        orr = g.oriented_rows(slice(tile.read[0], tile.read[1]),
                              slice(tile.read[2], tile.read[3]), (self.dx_row.size, self.ncols))
        geom = self._lit_geometry(g, vr, vc, mg, orr)
        need = out <= ceil  # NaN cells drop out here
        if geom is not None:
            D, wide = geom
            zo = np.ascontiguousarray(g.orient(z))
            Fi, Ff = g.Fi[orr], g.Ff[orr]
            core = _oriented_core(g, tile, zo.shape)
            lvl = np.empty(zo.shape, dtype=np.uint8)
            sweep_lit_levels(zo, Fi, Ff, D, self.tan_low, LIT_LEVELS, wide, *core, lvl)
            lvl = g.unorient(lvl[core[0]:core[1], core[2]:core[3]])  # the core's levels
            need &= lvl != 0  # level 0: the first row (traced above) was all there was
            if wide == 0 and math.isfinite(ceil) and need.mean() > DARK_SHARE:
                dark = self._dark(zo, g, Fi, Ff, D, v, ceil, tile)
                out[dark & need] = math.inf  # above the ceiling: every light hidden
                need &= ~dark
            for i in range(1, LIT_LEVELS.size):
                near = need & (lvl == i)
                if near.any():
                    # settled by the nearest LIT_LEVELS[i] rows: the far field is under
                    # the lowest ray
                    self._exact(z, band, min(self.maxsearch, float(LIT_LEVELS[i]) / v),
                                tile, out, ceil, None, near)
                    need &= ~near
        n = int(np.count_nonzero(need))
        if n:
            # block skipping pays once enough cells are left for the full trace (or the
            # pyramid is there already, from another azimuth of this tile)
            skip = pyramid if pyramid is not None and (
                pyramid or n * PYRAMID_PAYS >= z.size) else None
            self._exact(z, band, self.maxsearch, tile, out, ceil, skip, need)

    def _dark(self, zo, g, Fi, Ff, D, v, ceil, tile) -> np.ndarray:
        """The core's cells that :func:`sweep_dark` proves are above ``ceil`` (uniform grids).

        The proof reads the core and :data:`DARK_ROWS` rows toward the sun (and as many
        columns each side): points there are true points of the cells' paths inside the
        read window, and most dark cells' horizons are that near (the far ones are left
        to the trace). The window also stays inside the trace's reach (``t < maxsearch``
        on paths that advance ``v`` rows per grid unit); with Earth curvature the ceiling
        is raised by ``curv`` times its length.
        """
        lo, hi, clo, chi = _oriented_core(g, tile, zo.shape)
        m = zo.shape[1]
        a = max(0, lo - DARK_ROWS)
        cs = slice(max(0, clo - DARK_ROWS - 2), min(m, chi + DARK_ROWS + 2))
        sub = np.ascontiguousarray(zo[a:hi, cs])
        Ds = D[a:hi] - D[a]
        window = hi - a
        if math.isfinite(self.maxsearch):
            window = min(window, int(math.floor(self.maxsearch * v)) - 1)
        t = ceil
        if self.curv > 0.0 and window >= 1:
            span = float(np.max(Ds[window:] - Ds[:-window])) if window < Ds.size else float(Ds[-1])
            t = ceil + self.curv * span * (1.0 + 1e-9)
        dark_o = np.empty(sub.shape, dtype=np.bool_)
        sweep_dark(sub, Fi[a:hi], Ff[a:hi], Ds, t, max(window, 0), dark_o)
        return g.unorient(dark_o[lo - a:, clo - cs.start:chi - cs.start])  # the core's marks

    def _lit_geometry(self, g, vr, vc, mg, orr) -> tuple | None:
        """``(D, wide)`` for :func:`sweep_lit` over a read window, or None.

        ``vr, vc, mg`` are the window's per-row directions. On uniform grids the
        paths are exact translates of the sweep lines and ``D`` is their distance:
        ``wide = 0``. Where the cell size changes with the row, a path's direction
        at any point is interpolated between two rows' directions, so its advance
        per row (or column) and its metres per row lie between those rows' values
        (the ratio of two interpolations lies between the endpoint ratios). The
        lines' advance does too (north-south suns), or is the central row's
        (east-west suns), so a path strays from its line by at most ``W`` columns:
        the total variation of the per-row advance, or the window's length times
        its largest departure from the line's. ``wide = ceil(W)`` (at least 1)
        more columns on each side cover it, up to :data:`MAX_WIDE` (beyond, the
        proof would mark too few cells to pay: None); ``D`` then sums the smaller
        metres per step of each pair of rows, a lower bound of any path's
        distance.
        """
        n = orr.stop - orr.start
        if self.uniform:
            D = g.D[orr]
            return D - D[0], 0
        if g.transpose:
            # oriented rows are raster columns; lines are straight with the central row's slope
            adv = np.abs(vr / vc)  # raster rows per column at each raster row of the window
            line = float(g.Fi[1] + g.Ff[1]) if g.Fi.size > 1 else 0.0
            W = n * float(np.max(np.abs(adv - abs(line))))
            step = float(np.min(mg / np.abs(vc)))
            return (np.arange(n) * step, _wide(W)) if W < MAX_WIDE else None
        adv = vc / vr  # columns per row along the path, at each raster row
        per = mg / np.abs(vr)  # ground metres per row
        if g.flip:
            adv, per = adv[::-1], per[::-1]
        W = float(np.sum(np.abs(np.diff(adv))))
        if W >= MAX_WIDE or float(np.max(np.abs(adv))) > 1.0:
            # (where a row moves more than a column per row the lines skip columns: no proof)
            return None
        return np.concatenate([[0.0], np.cumsum(np.minimum(per[1:], per[:-1]))]), _wide(W)

    def _exact(self, z, band, reach, tile, out, ceil, pyramid=None, need=None):
        """Exact trace over the core into ``out`` (only where ``need``, when given).

        ``band`` holds the read window's per-band directions ``(vr, vc, mg)``
        (:func:`~demshade.paths.band_directions`).

        ``pyramid`` (a holder list, see :meth:`horizon`) enables block skipping: it
        pays on long paths only, so short near-field traces go without.
        """
        r0, r1, c0, c1 = tile.core_in_read
        vr, vc, mg = band
        pyr = _NO_PYRAMID
        if pyramid is not None and self.uniform:
            if not pyramid:
                with _PYRAMID_LOCK:  # (a tile's traces may run on several threads)
                    if not pyramid:
                        pyramid.append(max_pyramid(z))
            pyr = pyramid[0]

        check = checker()  # helper threads do not see the run's context

        def band(a, b):  # rows a..b of the core: disjoint slices of ``out``
            check()
            o = out[a - r0:b - r0]
            if self.uniform:
                sel = _EVERY if need is None else need[a - r0:b - r0]
                exact_horizon_uniform(z, float(vr[0]), float(vc[0]), float(mg[0]), reach,
                                      self.zmax, self.curv, self.tan_low, ceil, *pyr,
                                      sel, a, b, c0, c1, o)
            else:
                sel = _EVERY if need is None else need[a - r0:b - r0]
                exact_horizon(z, vr, vc, mg, reach, self.zmax, self.curv, self.tan_low, ceil, sel,
                              a, b, c0, c1, o)

        n = 4 * self.inner  # more bands than threads: the cost per row varies
        if self.inner == 1 or r1 - r0 < n:
            band(r0, r1)
            return
        cuts = [r0 + (r1 - r0) * k // n for k in range(n + 1)]
        with ThreadPoolExecutor(self.inner) as pool:
            list(pool.map(band, cuts[:-1], cuts[1:]))
