"""The bounded exact trace (block skipping, the lit and dark proofs, the ceiling) against the
plain trace.

The plain oracle is :func:`exact_horizon` (per-row directions, no pyramid, no
classification, no ceiling) over the whole raster. The bounded trace only
changes *which work* is done, so every intensity must be identical and
every horizon equal (below the floor, both are the floor; above the ceiling
only "above" matters).
"""

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import example, given, settings, strategies as st

import demshade
from demshade import horizon_model
from demshade.horizon_model import HorizonModel
from demshade.kernels.intensity import count_lit_rays
from demshade.kernels.raymarch import exact_horizon, exact_horizon_uniform, max_pyramid
from demshade.kernels.sweep import sweep_dark, sweep_lit, sweep_lit_levels
from demshade.paths import band_directions, march_directions, plan_sweep
from demshade.shader import LightSet
from demshade.sun import Sun
from demshade.tiling import Tile

from conftest import rough_terrain, shared

EVERY = np.zeros((0, 0), dtype=np.bool_)  # exact_horizon's ``need``: every cell


def spiky(rows, cols, seed):
    """Rough terrain with towers, a cliff and nodata holes: every kind of shadow."""
    z = rough_terrain(rows, cols, seed=seed, relief=400.0)
    rng = np.random.default_rng(seed)
    for _ in range(6):
        r, c = rng.integers(0, rows), rng.integers(0, cols)
        z[r, c] += rng.uniform(50, 400)  # one-cell towers
    z[:, cols // 3:] += 120.0  # a cliff
    z[rows // 2:rows // 2 + 3, 5:9] = np.nan
    return z


def plain_shade(z, **kw):
    """``demshade.shade`` with the plain trace of every cell (the oracle)."""
    horizon_model.BOUNDED = False
    try:
        return demshade.shade(z, **kw)
    finally:
        horizon_model.BOUNDED = True


def oracle_horizon(z, cell, az, t_floor, curv=0.0, maxsearch=math.inf):
    rows, cols = z.shape
    vr, vc, mg = march_directions(np.full(rows, cell[0]), np.full(rows, cell[1]), az)
    out = np.empty(z.shape)
    exact_horizon(z, vr, vc, mg, maxsearch, float(np.nanmax(z)), curv, t_floor, math.inf, EVERY,
                  0, rows, 0, cols, out)
    return out


@pytest.mark.parametrize("az", [0.0, 45.0, 90.0, 137.3, 200.0, 271.0, 315.0])
@pytest.mark.parametrize("alt", [1.0, 8.0, 30.0, 70.0])
def test_bounded_exact_counts_what_the_plain_trace_counts(az, alt):
    z = spiky(70, 90, seed=int(az + alt))
    cell = (30.0, 30.0)
    sun = Sun(az, alt)
    rays = 10
    groups = sun.ray_groups(rays)
    low = math.tan(math.radians(sun.lowest_lit_altitude(rays)))
    counts = np.zeros(z.shape)
    for g in groups:
        count_lit_rays(oracle_horizon(z, cell, g.azimuth, low), g.tan_alt, counts)
    want = (counts / rays).astype(np.float32)
    want[np.isnan(z)] = np.nan
    for tile in (None, 32):  # one tile, and tiles whose edges cut blocks and paths
        got = demshade.shade(z, cellsize=cell, azimuth=az, altitude=alt, rays=rays,
                             method="exact", tile_size=tile, curvature=False)
        np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("az", [20.0, 160.0, 250.0])
def test_bounded_horizons_equal_the_plain_trace(az):
    """The true horizon (sky view: no ceiling, floor 0), with curvature and a search limit."""
    z = spiky(64, 80, seed=7)
    cell = (25.0, 40.0)
    for curv, maxsearch in ((0.0, math.inf), (6.8e-8, math.inf), (0.0, 17.0)):
        model = HorizonModel(np.full(64, cell[0]), np.full(64, cell[1]), 80,
                             float(np.nanmax(z)), "exact", (az,), 0.0, maxsearch=maxsearch,
                             curv=curv)
        assert model.bounded
        tile = Tile(0, (0, 64, 0, 80), (0, 64, 0, 80), (0, 0, 0, 0))
        got = model.horizon(z, tile, az)
        want = oracle_horizon(z, cell, az, 0.0, curv, maxsearch)
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)


def test_ceiling_reports_every_hidden_cell_above_it():
    z = spiky(60, 60, seed=3)
    cell = (30.0, 30.0)
    az, ceil = 300.0, math.tan(math.radians(12.0))
    light = LightSet((Sun(az, 10.0),), "exact", 10)
    model = HorizonModel(np.full(60, 30.0), np.full(60, 30.0), 60, float(np.nanmax(z)),
                         "exact", light.azimuths, light.tan_low)
    assert model.bounded
    tile = Tile(0, (0, 60, 0, 60), (0, 60, 0, 60), (0, 0, 0, 0))
    got = model.horizon(z, tile, az, ceil)
    want = oracle_horizon(z, cell, az, model.tan_low)
    above = want > ceil
    assert above.any() and (~above & ~np.isnan(z)).any()
    assert np.all(got[above] > ceil)
    np.testing.assert_allclose(got[~above], want[~above], rtol=1e-12, atol=1e-12)


def test_geographic_grids_trace_every_cell_and_stop_at_the_ceiling():
    """Cell sizes that change per row take the plain per-row trace: same counts as with no
    ceiling at all."""
    z = spiky(60, 70, seed=9)
    dx = np.linspace(20.0, 26.0, 60)  # metres per cell east-west shrink with latitude
    dy = np.full(60, 30.0)
    got = demshade.shade(z, cellsize=(dx, dy), azimuth=240, altitude=6, rays=10,
                         method="exact", tile_size=32, curvature=False)
    vr, vc, mg = band_directions(dx, dy, 240)  # the paths' own directions
    sun = Sun(240, 6)
    low = math.tan(math.radians(sun.lowest_lit_altitude(10)))
    h = np.empty(z.shape)
    exact_horizon(z, vr, vc, mg, math.inf, float(np.nanmax(z)), 0.0, low, math.inf, EVERY, 0,
                  60, 0, 70, h)
    counts = np.zeros(z.shape)
    for g in sun.ray_groups(10):
        count_lit_rays(h, g.tan_alt, counts)
    want = (counts / 10).astype(np.float32)
    want[np.isnan(z)] = np.nan
    np.testing.assert_array_equal(got, want)
    assert 0 < np.nanmean(got) < 1


def test_block_skipping_changes_no_horizon_only_the_work():
    z = spiky(90, 70, seed=5)
    rows, cols = z.shape
    vr, vc, mg = march_directions(np.full(rows, 30.0), np.full(rows, 30.0), 123.0)
    pyr = max_pyramid(z)
    none = (np.zeros(1), np.zeros(1, dtype=np.int64), np.zeros(1, dtype=np.int64), 0)
    every = np.zeros((0, 0), dtype=np.bool_)
    outs = []
    for p in (pyr, none):
        out = np.empty(z.shape)
        exact_horizon_uniform(z, vr[0], vc[0], mg[0], math.inf, float(np.nanmax(z)), 0.0, 0.0,
                              math.inf, *p, every, 0, rows, 0, cols, out)
        outs.append(out)
    np.testing.assert_array_equal(outs[0], outs[1])


@given(rows=st.integers(1, 40), cols=st.integers(1, 40), seed=st.integers(0, 10_000))
@settings(max_examples=40, deadline=None)
def test_max_pyramid_bounds_every_block(rows, cols, seed):
    rng = np.random.default_rng(seed)
    z = rng.normal(size=(rows, cols)) * 100
    z[rng.random(z.shape) < 0.1] = np.nan
    pyr, off, width, levels = max_pyramid(z)
    for k in range(1, levels + 1):
        B = 1 << k
        for I in range(((rows - 1) >> k) + 1):
            for J in range(((cols - 1) >> k) + 1):
                # corners of the patches with origins in the block (clamped at the edges)
                blk = z[I * B:min(I * B + B + 1, rows), J * B:min(J * B + B + 1, cols)]
                want = np.nanmax(blk) if np.isfinite(blk).any() else -np.inf
                assert pyr[off[k] + I * width[k] + J] == want
    assert ((rows - 1) >> levels) == 0 and ((cols - 1) >> levels) == 0


@given(seed=st.integers(0, 10_000), az=st.floats(0, 359.9), alt=st.floats(0.5, 60),
       near=st.integers(1, 3))
@settings(max_examples=40, deadline=None)
def test_sweep_lit_only_marks_cells_whose_far_field_stays_under_the_line(seed, az, alt, near):
    """A marked cell's horizon is its near field's (or under the line): the proof holds."""
    rng = np.random.default_rng(seed)
    rows, cols = int(rng.integers(2, 40)), int(rng.integers(2, 40))
    z = rough_terrain(rows, cols, seed=seed, relief=float(rng.uniform(1, 500)))
    z[rng.random(z.shape) < 0.05] = np.nan
    dx = np.full(rows, 30.0)
    g = plan_sweep(dx, dx, az, cols)
    t_low = math.tan(math.radians(alt))
    zo = np.ascontiguousarray(g.orient(z))
    lit_o = np.empty(zo.shape, dtype=np.bool_)
    sweep_lit(zo, g.Fi, g.Ff, g.D, t_low, near, 0, 0, zo.shape[0], 0, zo.shape[1], lit_o)
    lit = np.empty(z.shape, dtype=np.bool_)
    g.orient(lit)[...] = lit_o
    full = oracle_horizon(z, (30.0, 30.0), az, t_low)
    vr, vc, mg = march_directions(dx, dx, az)
    v = abs(vc[0]) if g.transpose else abs(vr[0])
    near_h = np.empty(z.shape)
    exact_horizon(z, vr, vc, mg, near / max(v, 1e-12), float(np.nanmax(z)), 0.0, t_low,
                  math.inf, EVERY, 0, rows, 0, cols, near_h)
    assert not lit[np.isnan(z)].any()
    np.testing.assert_allclose(full[lit], near_h[lit], rtol=1e-12, atol=1e-12)


@given(seed=st.integers(0, 10_000), az=st.floats(0, 359.9), alt=st.floats(0.5, 50),
       lat=st.floats(-80, 80), span=st.floats(0.01, 20))
# found by this test: at 76-84 N the top rows move more columns than rows, against the
# sweep's axis, so the first band leaves the first patch there
@example(seed=1186, az=7.0, alt=1.0, lat=80.0, span=8.0)
@settings(max_examples=30, deadline=None)
def test_bounded_trace_on_geographic_grids_counts_what_the_plain_trace_counts(seed, az, alt,
                                                                             lat, span):
    """Cell sizes of a latitude band: east-west metres shrink with cos(latitude)."""
    rng = np.random.default_rng(seed)
    rows, cols = int(rng.integers(3, 50)), int(rng.integers(3, 50))
    z = rough_terrain(rows, cols, seed=seed, relief=float(rng.uniform(10, 800)))
    z[rng.random(z.shape) < 0.03] = np.nan
    lats = np.radians(np.linspace(lat + span / 2, lat - span / 2, rows))
    dx, dy = 90.0 * np.cos(lats), np.full(rows, 92.0)
    kw = dict(cellsize=(dx, dy), azimuth=az, altitude=alt, rays=10, method="exact",
              curvature=False)
    np.testing.assert_array_equal(demshade.shade(z, **kw), plain_shade(z, **kw))


@pytest.mark.parametrize("name", ["jacksboro_srtm3.tif", "rmnp_dem.tif",
                                  "exploradores_aster_dem.tif"])
def test_bounded_trace_equals_the_plain_trace_on_real_dems(name):
    from demshade import reading
    from demshade.grid import cell_sizes
    with reading.open_dem(shared(name)) as dem:
        z = dem.read((0, dem.grid.shape[0], 0, dem.grid.shape[1]))
        cells = cell_sizes(dem.grid)
    for az, alt in ((315, 5), (100, 20), (200, 45), (265, 12)):
        kw = dict(cellsize=cells, azimuth=az, altitude=alt, rays=10, method="exact",
                  tile_size=128)
        np.testing.assert_array_equal(demshade.shade(z, **kw), plain_shade(z, **kw))


@given(seed=st.integers(0, 10_000), az=st.floats(0, 359.9), alt=st.floats(0.5, 60),
       geographic=st.booleans())
@settings(max_examples=50, deadline=None)
def test_first_patch_bound_holds(seed, az, alt, geographic):
    """Where the first patch's corner slopes are under the line, the first band's exact
    horizon is too (the cell needs no near-field trace)."""
    from demshade.kernels.raymarch import first_patch_under
    rng = np.random.default_rng(seed)
    rows, cols = int(rng.integers(2, 30)), int(rng.integers(2, 30))
    z = rough_terrain(rows, cols, seed=seed, relief=float(rng.uniform(1, 300)))
    z[rng.random(z.shape) < 0.05] = np.nan
    dx = 30.0 * np.cos(np.radians(np.linspace(84, 70, rows))) if geographic else np.full(rows,
                                                                                         30.0)
    dy = np.full(rows, 31.0)
    vr, vc, mg = march_directions(dx, dy, az)
    t_low = math.tan(math.radians(alt))
    easy = np.empty(z.shape, dtype=np.bool_)
    g = plan_sweep(dx, dy, az, cols)
    first_patch_under(z, vr, vc, mg, t_low, g.transpose, 0, rows, 0, cols, easy)
    v = np.abs(vc if g.transpose else vr)
    h = np.empty(z.shape)
    for i in range(rows):  # each row's first band: at least as long as this reach
        i2 = min(max(i + int(np.sign(vr[i])), 0), rows - 1)
        reach = 1.0 / max(v[i], v[i2])
        exact_horizon(z, *band_directions(dx, dy, az), reach, float(np.nanmax(z)), 0.0, -1e9,
                      math.inf, EVERY, i, i + 1, 0, cols, h[i:i + 1])
    assert not easy[np.isnan(z)].any()
    assert np.all(h[easy] <= t_low + 1e-12)


@given(seed=st.integers(0, 10_000), az=st.floats(0, 359.9), ceil_deg=st.floats(0.5, 45),
       curv=st.sampled_from([0.0, 6.8e-8, 1e-5]), reach=st.sampled_from([math.inf, 3.0, 17.5]),
       window=st.integers(1, 40))
@settings(max_examples=60, deadline=None)
def test_sweep_dark_only_marks_cells_whose_horizon_clears_the_ceiling(seed, az, ceil_deg, curv,
                                                                      reach, window):
    """A marked cell's plain exact horizon is above the ceiling (with a search limit and Earth
    curvature as the bounded trace passes them: the window inside the reach, the ceiling
    raised by ``curv`` times the window's length), on rough terrain with nodata."""
    rng = np.random.default_rng(seed)
    rows, cols = int(rng.integers(3, 50)), int(rng.integers(5, 50))
    z = rough_terrain(rows, cols, seed=seed, relief=float(rng.uniform(1, 2500)))
    z[rng.random(z.shape) < 0.04] = np.nan
    dx, dy = np.full(rows, float(rng.uniform(5, 40))), np.full(rows, float(rng.uniform(5, 40)))
    g = plan_sweep(dx, dy, az, cols)
    vr, vc, mg = march_directions(dx, dy, az)
    v = abs(vc[0]) if g.transpose else abs(vr[0])
    zo = np.ascontiguousarray(g.orient(z))
    if math.isfinite(reach):
        window = min(window, math.floor(reach * v) - 1)
    D = g.D - g.D[0]
    ceil = math.tan(math.radians(ceil_deg))
    t = ceil
    if curv > 0 and 1 <= window:
        span = float(np.max(D[window:] - D[:-window])) if window < D.size else float(D[-1])
        t = ceil + curv * span * (1 + 1e-9)
    dark_o = np.empty(zo.shape, dtype=np.bool_)
    sweep_dark(zo, g.Fi, g.Ff, D, t, max(window, 0), dark_o)
    dark = g.unorient(dark_o)
    h = np.empty(z.shape)
    exact_horizon(z, vr, vc, mg, reach, float(np.nanmax(z)), curv, 0.0, math.inf, EVERY, 0,
                  rows, 0, cols, h)
    assert not dark[np.isnan(z)].any()
    assert np.all(h[dark] > ceil)


def count_dark(monkeypatch):
    """Cells that the dark proof marks, over the run (a list holding one count)."""
    marked = [0]

    def counting(z, Fi, Ff, D, t_ceil, window, out):
        sweep_dark(z, Fi, Ff, D, t_ceil, window, out)
        marked[0] += int(out.sum())

    monkeypatch.setattr(horizon_model, "sweep_dark", counting)
    return marked


@pytest.mark.parametrize("az, alt", [(135.0, 20.0), (315.0, 30.0), (80.0, 8.0), (200.0, 4.0)])
def test_dark_proof_fires_on_rugged_terrain_at_low_sun_and_changes_no_answer(monkeypatch, az,
                                                                            alt):
    """Rugged terrain, low sun, tiles (their halos cut paths): a good share of the cells is
    proven dark with no trace, and every intensity is the plain trace's, bit for bit, with and
    without Earth curvature and with a search limit."""
    z = spiky(150, 140, seed=int(az)) * 4.0  # 1.6 km of relief over 4.5 km
    for kw in (dict(curvature=False), dict(curvature=True), dict(curvature=False, maxsearch=40)):
        kw.update(cellsize=(30.0, 30.0), azimuth=az, altitude=alt, rays=10, method="exact",
                  tile_size=64)
        marked = count_dark(monkeypatch)
        got = demshade.shade(z, **kw)
        assert marked[0] > 0.1 * z.size
        assert np.nanmean(got == 0) > 0.15  # the scene has its dark share
        np.testing.assert_array_equal(got, plain_shade(z, **kw))


@pytest.mark.parametrize("curv, maxsearch", [(0.0, math.inf), (1e-5, math.inf), (0.0, 12.0)])
def test_dark_cells_are_reported_above_the_ceiling(monkeypatch, curv, maxsearch):
    """Through the model: cells the dark proof settles are above the ceiling, as the plain
    trace finds them; every other cell's horizon is the plain trace's."""
    z = spiky(120, 100, seed=4) * 5.0
    cell = (30.0, 30.0)
    az, ceil = 140.0, math.tan(math.radians(15.0))
    light = LightSet((Sun(az, 12.0),), "exact", 10)
    model = HorizonModel(np.full(120, 30.0), np.full(120, 30.0), 100, float(np.nanmax(z)),
                         "exact", light.azimuths, light.tan_low, maxsearch=maxsearch, curv=curv)
    tile = Tile(0, (0, 120, 0, 100), (0, 120, 0, 100), (0, 0, 0, 0))
    marked = count_dark(monkeypatch)
    got = model.horizon(z, tile, az, ceil)
    assert marked[0] > 0.1 * z.size
    want = oracle_horizon(z, cell, az, model.tan_low, curv, maxsearch)
    above = want > ceil
    assert np.all(got[above] > ceil)
    np.testing.assert_allclose(got[~above], want[~above], rtol=1e-12, atol=1e-12)


def oriented_terrain(seed, az, geographic, side):
    """``(rng, sweep geometry, oriented heights, D)`` of a random rough raster of at most
    ``side`` x ``side`` cells with 5 % nodata, on a uniform or a geographic grid, for the
    proofs' kernels."""
    rng = np.random.default_rng(seed)
    rows, cols = int(rng.integers(2, side)), int(rng.integers(2, side))
    z = rough_terrain(rows, cols, seed=seed, relief=float(rng.uniform(1, 500)))
    z[rng.random(z.shape) < 0.05] = np.nan
    dx = (30.0 * np.cos(np.radians(np.linspace(60, 50, rows))) if geographic
          else np.full(rows, 30.0))
    g = plan_sweep(dx, np.full(rows, 31.0), az, cols)
    zo = np.ascontiguousarray(g.orient(z))
    n = zo.shape[0]
    return rng, g, zo, (g.D[:n] if g.D.size >= n else np.arange(n) * 31.0)


@given(seed=st.integers(0, 10_000), az=st.floats(0, 359.9), alt=st.floats(0.5, 60),
       near=st.integers(1, 3), wide=st.integers(0, 2), geographic=st.booleans())
@settings(max_examples=60, deadline=None)
def test_sweep_lit_over_a_core_marks_what_the_sweep_of_every_line_marks(seed, az, alt, near,
                                                                        wide, geographic):
    """Sweeping only the lines through a core (a tile's, inside its halo) changes no mark in
    it, and marks nothing outside it."""
    rng, g, zo, D = oriented_terrain(seed, az, geographic, 45)
    n, m = zo.shape
    ra, rb = sorted(int(x) for x in rng.integers(0, n + 1, 2))
    ca, cb = sorted(int(x) for x in rng.integers(0, m + 1, 2))
    t_low = math.tan(math.radians(alt))
    every = np.empty(zo.shape, dtype=np.bool_)
    sweep_lit(zo, g.Fi, g.Ff, D, t_low, near, wide, 0, n, 0, m, every)
    core = np.empty(zo.shape, dtype=np.bool_)
    sweep_lit(zo, g.Fi, g.Ff, D, t_low, near, wide, ra, rb, ca, cb, core)
    inside = np.zeros(zo.shape, dtype=np.bool_)
    inside[ra:rb, ca:cb] = True
    np.testing.assert_array_equal(core[inside], every[inside])
    assert not core[~inside].any()


@given(seed=st.integers(0, 10_000), az=st.floats(0, 359.9), alt=st.floats(0.5, 60),
       wide=st.integers(0, 2), geographic=st.booleans(), core=st.booleans())
@settings(max_examples=60, deadline=None)
@example(seed=3, az=135.0, alt=20.0, wide=0, geographic=False, core=False)
def test_sweep_lit_levels_marks_what_sweep_lit_marks_at_every_near_field(seed, az, alt, wide,
                                                                         geographic, core):
    """One pass of the levels proof gives, for each near field ``levels[i]``, exactly the
    cells that :func:`sweep_lit` with that near field marks (the first level that marks a
    cell is its level; every later one marks it too), over a core or the whole window."""
    rng, g, zo, D = oriented_terrain(seed, az, geographic, 90)
    n, m = zo.shape
    ra, rb, ca, cb = 0, n, 0, m
    if core:
        ra, rb = sorted(int(x) for x in rng.integers(0, n + 1, 2))
        ca, cb = sorted(int(x) for x in rng.integers(0, m + 1, 2))
    t_low = math.tan(math.radians(alt))
    levels = horizon_model.LIT_LEVELS
    got = np.empty(zo.shape, dtype=np.uint8)
    sweep_lit_levels(zo, g.Fi, g.Ff, D, t_low, levels, wide, ra, rb, ca, cb, got)
    assert set(np.unique(got)) <= {*range(levels.size), 255}
    for i, near in enumerate(levels):
        want = np.empty(zo.shape, dtype=np.bool_)
        sweep_lit(zo, g.Fi, g.Ff, D, t_low, int(near), wide, ra, rb, ca, cb, want)
        np.testing.assert_array_equal(got <= i, want, err_msg=f"near {near}")


@pytest.mark.parametrize("az", np.arange(0.0, 360.0, 22.5))
def test_sweep_lit_sees_a_lone_spike_in_every_column_of_the_lines_range(az):
    """One tall spike on near-flat ground: every cell whose path passes it beyond the near
    field is shadowed there, so the lit proof must not mark it. Sun along an axis (the path
    runs on the line's own column, the first of its range) and on the diagonals (the line
    steps a column every row: the stepped row's columns) put the spike on the columns the
    proof's maxima must not leave out."""
    n = 21
    z = rough_terrain(n, n, seed=int(az), relief=2.0)
    z[n // 2, n // 2 + int(az) % 3 - 1] += 300.0  # above a 5 degree ray up to 114 cells off
    dx = np.full(n, 30.0)
    g = plan_sweep(dx, dx, az, n)
    vr, vc, mg = march_directions(dx, dx, az)
    v = abs(vc[0]) if g.transpose else abs(vr[0])
    zo = np.ascontiguousarray(g.orient(z))
    t_low = math.tan(math.radians(5.0))
    full = oracle_horizon(z, (30.0, 30.0), az, t_low)
    for near in (1, 2):
        lit_o = np.empty(zo.shape, dtype=np.bool_)
        sweep_lit(zo, g.Fi, g.Ff, g.D, t_low, near, 0, 0, n, 0, n, lit_o)
        lit = g.unorient(lit_o)
        near_h = np.empty(z.shape)
        exact_horizon(z, vr, vc, mg, near / max(v, 1e-12), float(np.nanmax(z)), 0.0, t_low,
                      math.inf, EVERY, 0, n, 0, n, near_h)
        far = full > near_h + 1e-9  # the spike beyond the near field
        assert far.sum() >= 3 and lit.mean() > 0.5  # the scene tests something
        np.testing.assert_allclose(full[lit], near_h[lit], rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("seed", range(4))
def test_sweep_lit_covers_the_stray_of_paths_on_geographic_grids(seed):
    """Cell sizes of a high-latitude band: paths stray from their lines by up to ``wide``
    columns either side (as the model bounds it), and towers on near-flat ground stand in
    those columns for some cells; no cell that one shadows beyond the near field is marked."""
    rng = np.random.default_rng(seed)
    n = 40
    z = rough_terrain(n, n, seed=seed, relief=2.0)
    z[rng.integers(0, n, 6), rng.integers(0, n, 6)] += 300.0
    lat, span = rng.uniform(40, 80), rng.uniform(5, 30)
    dx = 90.0 * np.cos(np.radians(np.linspace(lat + span / 2, lat - span / 2, n)))
    dy = np.full(n, 92.0)
    azs = tuple(float(a) for a in np.arange(0.0, 360.0, 15.0) + seed)
    t_low = math.tan(math.radians(3.0))
    model = HorizonModel(dx, dy, n, float(z.max()), "exact", azs, t_low)
    wides = set()
    for az in azs:
        g, (vr, vc, mg) = model._sweeps[az], model._dirs[az]
        geom = model._lit_geometry(g, vr, vc, mg, slice(0, n))  # the caller's (D, wide)
        if geom is None:
            continue
        D, wide = geom
        wides.add(wide)
        band = band_directions(dx, dy, az)  # the trace's paths
        v = max(float(np.abs(vc if g.transpose else vr).min()), 1e-12)
        zo = np.ascontiguousarray(g.orient(z))
        full = np.empty(z.shape)
        exact_horizon(z, *band, math.inf, float(z.max()), 0.0, t_low, math.inf, EVERY, 0, n,
                      0, n, full)
        for near in (1, 2):
            lit_o = np.empty(zo.shape, dtype=np.bool_)
            sweep_lit(zo, g.Fi, g.Ff, D, t_low, near, wide, 0, n, 0, n, lit_o)
            lit = g.unorient(lit_o)
            near_h = np.empty(z.shape)
            exact_horizon(z, *band, near / v, float(z.max()), 0.0, t_low, math.inf, EVERY, 0,
                          n, 0, n, near_h)
            assert lit.mean() > 0.3
            np.testing.assert_allclose(full[lit], near_h[lit], rtol=1e-12, atol=1e-12)
    assert len(wides) >= 2  # more than the least margin


@pytest.fixture
def plain_runs(monkeypatch):
    """The models that take the plain trace, with the run's own BOUNDED_MIN_CELLS (the
    suite sets it to 0)."""
    monkeypatch.setattr(horizon_model, "BOUNDED_MIN_CELLS", 1 << 18)
    models = []
    real = horizon_model.HorizonModel._plain

    def plain(self, *a):
        models.append(self)
        return real(self, *a)

    monkeypatch.setattr(horizon_model.HorizonModel, "_plain", plain)
    return models


def test_small_runs_of_one_horizon_skip_the_proofs_and_runs_of_many_keep_them(plain_runs):
    """Below BOUNDED_MIN_CELLS cells x traces a run takes the plain trace (no proof kernel
    to compile on a first run); a model of many azimuths, or one derived from such a
    template (sun hours' per-direction models), keeps the bounded trace. Same answers."""
    z = spiky(300, 300, seed=2)  # 90,000 cells
    rows, cols = z.shape
    dx = np.full(rows, 30.0)
    tile = Tile(0, (0, rows, 0, cols), (0, rows, 0, cols), (0, 0, 0, 0))
    t = math.tan(math.radians(10.0))
    one = HorizonModel(dx, dx, cols, float(np.nanmax(z)), "exact", (135.0,), t)
    many = HorizonModel(dx, dx, cols, float(np.nanmax(z)), "exact",
                        tuple(7.5 * k for k in range(48)), t)
    derived = dataclasses.replace(many, azimuths=(135.0,))
    assert (one.traces, many.traces, derived.traces) == (1, 48, 48)
    a = one.horizon(z, tile, 135.0)
    assert [m.traces for m in plain_runs] == [1]
    b = derived.horizon(z, tile, 135.0)
    c = many.horizon(z, tile, 135.0)
    assert [m.traces for m in plain_runs] == [1]  # neither took the plain trace
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(a, c)


def test_runs_of_many_passes_keep_the_proofs_on_small_rasters(plain_runs, tmp_path):
    """An animation's frames are separate passes of one azimuth each, but the run traces
    many horizons: it keeps the bounded trace (RUN_TRACES) where a single shade of the same
    small raster takes the plain one; sun hours' exact path too."""
    import pathlib

    from demshade import animate
    from demshade.sunhours import sun_hours_file

    calls = plain_runs
    dem = str(pathlib.Path(__file__).parents[1] / "sample_data" / "jacksboro_srtm3.tif")
    demshade.shade_file(dem, str(tmp_path / "one.tif"))  # 138,000 cells, one horizon
    assert len(calls) > 0
    calls.clear()
    animate.animate(dem, str(tmp_path / "frames"), animate.rotation(6, 20.0))
    sun_hours_file(dem, str(tmp_path / "h.tif"), date="2026-06-21", every="2h",
                   quality="exact")
    assert calls == []
    assert horizon_model.RUN_TRACES.get() == 0  # reset after the run
