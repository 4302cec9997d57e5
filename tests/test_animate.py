"""Animate: frames equal single shade runs, shared passes, resume, sun path, GIF/WebP/APNG/MP4."""

import math
import os

import numpy as np
import pytest
import rasterio
import rasterio.warp
from PIL import Image

import demshade
from demshade import animate as anim
from demshade.cli.main import cli

from conftest import shared

DEM = "storml_elev_nodata.tif"


def _read(path):
    with rasterio.open(path) as ds:
        return ds.read(1, masked=True).astype("float32").filled(np.nan)


def test_rotation_frames_equal_single_shade_runs(tmp_path, runner):
    out = tmp_path / "f"
    res = runner.invoke(cli, ["animate", shared(DEM), "-o", str(out), "--frames", "6", "-e",
                              "20", "--dtype", "float32", "-j", "2"])
    assert res.exit_code == 0, res.output
    names = sorted(os.listdir(out))
    assert names == [f"frame_{k:04d}.tif" for k in range(1, 7)]
    with rasterio.open(shared(DEM)) as d, rasterio.open(out / names[1]) as f:
        assert (f.crs, f.transform, f.shape) == (d.crs, d.transform, d.shape)
    demshade.shade_file(shared(DEM), str(tmp_path / "one.tif"), azimuth=60.0, altitude=20.0)
    assert np.array_equal(_read(out / names[1]), _read(tmp_path / "one.tif"), equal_nan=True)


def test_same_azimuth_frames_share_one_pass(tmp_path):
    frames = anim.azimuth_range("300:300:1", "5:45:10")
    assert [f.altitude for f in frames] == [5, 15, 25, 35, 45]
    # (a shared pass plans curvature and method for its lowest sun; pin both to compare bits)
    r = anim.animate(shared(DEM), str(tmp_path / "f"), frames, dtype="float32", curvature=False,
                     method="sweep")
    assert r["passes"] == 1 and len(r["frames"]) == 5
    demshade.shade_file(shared(DEM), str(tmp_path / "one.tif"), azimuth=300, altitude=25,
                        curvature=False, method="sweep")
    assert np.array_equal(_read(r["frames"][2]), _read(tmp_path / "one.tif"), equal_nan=True)


def test_resume_redoes_only_missing_broken_or_different_frames(tmp_path, runner):
    out = tmp_path / "f"
    args = ["animate", shared(DEM), "-o", str(out), "--frames", "5", "-j", "1"]
    assert runner.invoke(cli, args).exit_code == 0
    paths = sorted(out.iterdir())
    os.unlink(paths[2])
    with open(paths[4], "wb") as fh:
        fh.write(b"not a tiff")
    stamp = {p: os.stat(p).st_mtime_ns for p in (paths[0], paths[1], paths[3])}
    res = runner.invoke(cli, args + ["--resume", "-v"])
    assert res.exit_code == 0, res.output
    assert "3 kept" in res.output
    assert all(os.stat(p).st_mtime_ns == t for p, t in stamp.items())
    assert _read(paths[4]).shape == _read(paths[0]).shape
    # other parameters: nothing is kept
    res = runner.invoke(cli, args + ["--resume", "-v", "-e", "40"])
    assert "0 kept" in res.output, res.output
    # neither --resume nor --overwrite: refused, frames untouched
    res = runner.invoke(cli, args)
    assert res.exit_code == 1 and "--resume" in res.output


def test_sun_path_frames_and_dark_night(tmp_path):
    frames = anim.sun_path(shared(DEM), "2026-06-21", "00:00", "12:00", "3h", "-06:00")
    assert len(frames) == 5
    assert frames[0].altitude < 0 < frames[3].altitude   # midnight below, 09:00 above
    assert "2026-06-21 00:00" in frames[0].label
    r = anim.animate(shared(DEM), str(tmp_path / "f"), frames[:2], dtype="float32")
    night = _read(r["frames"][0])
    assert np.nanmax(night) == 0.0


@pytest.mark.parametrize("flag,ext", [("--gif", ".gif"), ("--webp", ".webp"),
                                      ("--apng", ".png"), ("--mp4", ".mp4")])
def test_animation_files(tmp_path, runner, flag, ext):
    if flag == "--mp4":
        pytest.importorskip("imageio_ffmpeg")
    anim_path = tmp_path / f"a{ext}"
    res = runner.invoke(cli, ["animate", shared(DEM), "-o", str(tmp_path / "f"), "--frames",
                              "4", flag, str(anim_path), "--fps", "5", "--label",
                              "--size", "100"])
    assert res.exit_code == 0, res.output
    if flag == "--mp4":
        import imageio.v3 as iio
        video = iio.imread(anim_path)
        assert video.shape[0] == 4 and video.shape[1] % 16 == 0
        return
    im = Image.open(anim_path)
    assert im.n_frames == 4 and max(im.size) == 100
    if flag != "--webp":  # pillow does not report WebP frame durations
        im.seek(1)
        assert im.info.get("duration") == 200


def test_over_imagery_frames_are_composites(tmp_path, runner):
    out = tmp_path / "f"
    res = runner.invoke(cli, ["animate", shared("rmnp_dem.tif"), "-o", str(out), "--frames", "2",
                              "--over", shared("rmnp_rgb.tif"), "--min-light", "0.2",
                              "--gif", str(tmp_path / "a.gif")])
    assert res.exit_code == 0, res.output
    with rasterio.open(shared("rmnp_rgb.tif")) as i, rasterio.open(out / "frame_0001.tif") as f:
        assert (f.count, f.dtypes, f.crs, f.transform) == (i.count, i.dtypes, i.crs, i.transform)
    assert Image.open(tmp_path / "a.gif").n_frames == 2
    assert sorted(os.listdir(out)) == ["frame_0001.tif", "frame_0002.tif"]  # no temp left


@pytest.mark.parametrize("args,msg", [
    (["--azimuths", "10:5:1"], "STOP"),
    (["--azimuths", "abc"], "START:STOP:STEP"),
    (["--date", "2026-06-21", "--every", "soon"], "--every"),
    (["--date", "2026-06-21", "--tz", "Mars/Olympus"], "--tz"),
    (["--frames", "4", "--azimuths", "0:90:10"], "give one of them"),
    (["--altitudes", "5:10:1"], "goes with --azimuths"),
    (["--every", "5min"], "goes with --date"),
    (["--azimuths", "0:90:45", "--altitudes", "5:60:5"], "same number"),
])
def test_animate_usage_errors(tmp_path, runner, args, msg):
    res = runner.invoke(cli, ["animate", shared(DEM), "-o", str(tmp_path / "f"), *args])
    assert res.exit_code == 2 and msg in res.output, res.output
    assert not (tmp_path / "f").exists()


def test_missing_imagery_is_an_input_error(tmp_path, runner):
    """A missing --over imagery is an input problem (1), as in shade (see test_exit_codes)."""
    res = runner.invoke(cli, ["animate", shared(DEM), "-o", str(tmp_path / "f"), "--frames", "2",
                              "--over", "/nonexistent/img.tif"])
    assert res.exit_code == 1 and "no such file" in res.output, res.output
    assert not (tmp_path / "f").exists()


def test_animation_in_a_missing_folder_is_an_output_error(tmp_path, runner):
    res = runner.invoke(cli, ["animate", shared(DEM), "-o", str(tmp_path / "f"), "--frames", "2",
                              "--gif", "/nonexistent/a.gif"])
    assert res.exit_code == 1 and "does not exist" in res.output, res.output
    assert not (tmp_path / "f").exists()


def test_existing_animation_is_refused_before_any_work(tmp_path, runner):
    gif = tmp_path / "a.gif"
    gif.write_bytes(b"old")
    res = runner.invoke(cli, ["animate", shared(DEM), "-o", str(tmp_path / "f"), "--frames", "2",
                              "--gif", str(gif)])
    # an output problem found before work: exit 1, as for every command's existing output
    assert res.exit_code == 1 and "--overwrite" in res.output
    assert not (tmp_path / "f").exists() and gif.read_bytes() == b"old"
    res = runner.invoke(cli, ["animate", shared(DEM), "-o", str(tmp_path / "f"), "--frames", "2",
                              "--gif", str(gif), "--overwrite"])
    assert res.exit_code == 0 and Image.open(gif).n_frames == 2


# -- --date frames from horizons traced once (interpolated) ---------------------------

def _frames_of_day(dem, date, every="10min"):
    """The sun's path from 05:00 to 21:00 local mean solar time (as bench/animate.py)."""
    with rasterio.open(dem) as ds:

        x, y = ds.transform * (ds.width / 2, ds.height / 2)
        lon = rasterio.warp.transform(ds.crs, "EPSG:4326", [x], [y])[0][0]
    m = round(lon / 15.0 * 60.0)
    tz = f"{'+' if m >= 0 else '-'}{abs(m) // 60:02d}:{abs(m) % 60:02d}"
    return anim.sun_path(dem, date, "05:00", "21:00", every, tz)


def _stack(paths):
    return np.stack([_read(p) for p in paths])


def test_interpolated_frames_within_the_documented_bound(tmp_path):
    """README, Animate: over a day's frames the interpolated path errs at most 0.006 in mean
    absolute intensity, at most 1.1 % of the cells differ, the worst frame's mean at most
    0.03 (measured on the sample DEMs and two more by bench/animate.py)."""
    dem = shared("storml_elev_filled.tif")
    frames = _frames_of_day(dem, "2026-12-21")
    exact = anim.animate(dem, str(tmp_path / "e"), frames, dtype="float32")
    interp = anim.animate(dem, str(tmp_path / "i"), frames, dtype="float32", directions=48)
    assert interp["passes"] == 1 and exact["passes"] > 40
    e, i = _stack(exact["frames"]), _stack(interp["frames"])
    ok = ~np.isnan(e)
    np.testing.assert_array_equal(ok, ~np.isnan(i))
    d = np.abs(e - i)
    assert 0 < np.mean(d[ok]) <= 0.006
    assert np.mean(d[ok] > 0) <= 0.011
    assert max(float(np.mean(d[k][ok[k]])) for k in range(len(frames))) <= 0.03
    # a night frame is dark either way, and the day has shadows to compare
    assert np.nanmax(i[0]) == 0.0 == np.nanmax(e[0])
    assert np.nanmin(e[len(frames) // 2]) < 1.0


def test_interpolated_frames_equal_sun_hours_steps_counted(tmp_path):
    """Frames at sun hours' own steps, counted against the same horizons: each frame's lit
    rays summed over the day, times the hours per ray, are the sun-hours file bit for bit."""
    from demshade import sunhours as sh

    dem = shared("storml_elev_filled.tif")
    with demshade.reading.open_dem(dem) as d:
        lon, lat, elev, conv = sh.place_of(d, 1.0)
    path = sh.SunPath.over(lon, lat, sh.dates_of("2026-06-21"), "30min", elev, conv)
    frames = [anim.Frame(float(a), float(e), "") for a, e in zip(path.azimuths, path.altitudes,
                                                                  strict=True)]
    r = anim.animate(dem, str(tmp_path / "f"), frames, dtype="float32", directions=48,
                     workers=1)
    lit = np.rint(_stack(r["frames"]).astype(np.float64) * 10.0)  # rays escaping, of 10
    assert np.nanmax(lit) == 10 and np.nanmin(lit) == 0
    sh.sun_hours_file(dem, tmp_path / "h.tif", date="2026-06-21", every="30min", workers=1)
    want = _read(tmp_path / "h.tif")
    got = (path.step_hours / 10 * np.sum(lit, axis=0)).astype(np.float32)
    np.testing.assert_array_equal(np.isnan(got), np.isnan(want))
    ok = ~np.isnan(want)
    np.testing.assert_array_equal(got[ok].view(np.uint32), want[ok].view(np.uint32))


def test_exact_quality_keeps_per_frame_passes_equal_to_shade(tmp_path, runner):
    """--date --quality exact: each frame is its own shade run (the frames as before the
    interpolated path), bit for bit; the default differs from it somewhere."""
    dem = shared(DEM)
    base = ["animate", dem, "--date", "2026-06-21", "--from", "06:00", "--to", "18:00",
            "--every", "3h", "--tz", "-07:00", "--dtype", "float32", "-j", "1", "-v"]
    res = runner.invoke(cli, [*base, "-o", str(tmp_path / "e"), "--quality", "exact"])
    assert res.exit_code == 0, res.output
    assert "5 passes over the data" in res.output
    frames = anim.sun_path(dem, "2026-06-21", "06:00", "18:00", "3h", "-07:00")
    for k, f in enumerate(frames):
        one = tmp_path / f"one{k}.tif"
        demshade.shade_file(dem, str(one), azimuth=f.azimuth, altitude=f.altitude,
                            quality="exact", warn_no_shadow=False)
        got = _read(tmp_path / "e" / f"frame_{k + 1:04d}.tif")
        assert np.array_equal(got, _read(one), equal_nan=True), k
    res = runner.invoke(cli, [*base, "-o", str(tmp_path / "i")])
    assert res.exit_code == 0, res.output
    assert "1 passes over the data" in res.output
    diff = [not np.array_equal(_read(tmp_path / "i" / f"frame_{k + 1:04d}.tif"),
                               _read(tmp_path / "e" / f"frame_{k + 1:04d}.tif"), equal_nan=True)
            for k in range(len(frames))]
    assert any(diff)


def test_cli_date_interpolated_end_to_end(tmp_path, runner):
    dem = shared(DEM)
    out = tmp_path / "f"
    args = ["animate", dem, "-o", str(out), "--date", "2026-12-21", "--from", "07:00", "--to",
            "17:00", "--every", "1h", "--tz", "-07:00", "--gif", str(tmp_path / "a.gif"),
            "--size", "60", "-v"]
    res = runner.invoke(cli, args)
    assert res.exit_code == 0, res.output
    names = sorted(os.listdir(out))
    assert names == [f"frame_{k:04d}.tif" for k in range(1, 12)]
    assert Image.open(tmp_path / "a.gif").n_frames >= 10  # (pillow merges equal frames)
    with rasterio.open(dem) as d, rasterio.open(out / names[5]) as f:
        assert (f.crs, f.transform, f.shape, f.dtypes[0]) == (d.crs, d.transform, d.shape,
                                                              "uint8")
        tags = f.tags()
    assert '"interpolated_directions": 48' in tags["DEMSHADE_FRAME"]
    assert "interpolated between 48 directions" in tags["DEMSHADE_HORIZONS"]
    assert "6 of 11" in tags["DEMSHADE_FRAME_NUMBER"]
    noon = _read(out / names[5])
    assert np.nanmin(noon) < 254 < np.nanmax(noon) + 1  # shadows and full sun
    # --resume keeps them all; --directions 16 is other frames (a different tag)
    res = runner.invoke(cli, [*args, "--resume"])
    assert res.exit_code == 0 and "11 kept" in res.output, res.output
    res = runner.invoke(cli, [*args[:-3], "-v", "--resume", "--directions", "16"])
    assert res.exit_code == 0 and "0 kept" in res.output, res.output
    with rasterio.open(out / names[5]) as f:
        assert '"interpolated_directions": 16' in f.tags()["DEMSHADE_FRAME"]
    # --quality exact redoes them as per-frame passes
    res = runner.invoke(cli, [*args[:-3], "-v", "--resume", "--quality", "exact"])
    assert res.exit_code == 0 and "0 kept" in res.output, res.output
    with rasterio.open(out / names[5]) as f:
        assert "interpolated" not in f.tags()["DEMSHADE_FRAME"]


def test_cli_date_interpolated_over_imagery(tmp_path, runner):
    out = tmp_path / "f"
    res = runner.invoke(cli, ["animate", shared("rmnp_dem.tif"), "-o", str(out), "--date",
                              "2026-06-21", "--from", "08:00", "--to", "10:00", "--every", "1h",
                              "--tz", "-07:00", "--over", shared("rmnp_rgb.tif")])
    assert res.exit_code == 0, res.output
    assert sorted(os.listdir(out)) == ["frame_0001.tif", "frame_0002.tif", "frame_0003.tif"]
    with rasterio.open(shared("rmnp_rgb.tif")) as i, rasterio.open(out / "frame_0002.tif") as f:
        assert (f.count, f.dtypes, f.crs, f.transform) == (i.count, i.dtypes, i.crs, i.transform)
        assert '"interpolated_directions": 48' in f.tags()["DEMSHADE_FRAME"]


@pytest.mark.parametrize("kw", [{"rays": None}, {"lambert": True}, {"quality": "draft"}],
                         ids=["analytic", "lambert", "draft"])
def test_interpolated_frames_other_options_near_exact(tmp_path, kw):
    """The analytic disc, the Lambert cosine and the draft preset take the interpolated path
    too, near their own per-frame frames."""
    dem = shared(DEM)
    frames = anim.sun_path(dem, "2026-06-21", "06:00", "19:00", "1h", "-07:00")
    e = _stack(anim.animate(dem, str(tmp_path / "e"), frames, dtype="float32", **kw)["frames"])
    i = _stack(anim.animate(dem, str(tmp_path / "i"), frames, dtype="float32", directions=48,
                            **kw)["frames"])
    ok = ~np.isnan(e)
    d = np.abs(e - i)[ok]
    assert np.mean(d) <= 0.01 and np.mean(d > 1e-3) <= 0.03
    if kw.get("lambert") or kw.get("rays", 10) is None:
        assert len(np.unique(i[ok])) > 100  # continuous values, not ray counts


@pytest.mark.parametrize("args,msg", [
    (["--frames", "4", "--directions", "16"], "--directions goes with --date"),
    (["--date", "2026-06-21", "--directions", "16", "--quality", "exact"], "give one of them"),
    (["--date", "2026-06-21", "--directions", "16", "--method", "sweep"], "give one of them"),
    (["--date", "2026-06-21", "--directions", "3"], "--directions"),
])
def test_directions_usage_errors(tmp_path, runner, args, msg):
    res = runner.invoke(cli, ["animate", shared(DEM), "-o", str(tmp_path / "f"), *args])
    assert res.exit_code == 2 and msg in res.output, res.output
    assert not (tmp_path / "f").exists()


def test_library_directions_refusals(tmp_path):
    frames = anim.rotation(2, 20.0)
    for kw in ({"directions": 2}, {"directions": 16, "quality": "exact"},
               {"directions": 16, "method": "exact"}):
        with pytest.raises(demshade.UsageError):
            anim.animate(shared(DEM), str(tmp_path / "f"), frames, **kw)
    assert not (tmp_path / "f").exists()


def test_interpolated_frames_in_batches_equal_one_pass(tmp_path, monkeypatch):
    """Frames whose arrays do not fit --memory-limit beside the plan are made in several
    passes (each tracing its frames' horizons): the same frames."""
    dem = shared(DEM)
    frames = anim.sun_path(dem, "2026-06-21", "06:00", "18:00", "2h", "-07:00")
    one = anim.animate(dem, str(tmp_path / "a"), frames, dtype="float32", directions=48,
                       curvature=False)
    monkeypatch.setattr(anim._FramePass, "frame_mb",
                        lambda self: (self.opts.memory_mb - self.plan_mb) / 2.5)
    many = anim.animate(dem, str(tmp_path / "b"), frames, dtype="float32", directions=48,
                        curvature=False)
    assert one["passes"] == 1 and many["passes"] == 4
    a, b = _stack(one["frames"]), _stack(many["frames"])
    ok = ~np.isnan(a)
    assert np.mean(np.abs(a - b)[ok]) <= 0.002


def test_date_resume_writes_the_frames_of_an_uninterrupted_run(tmp_path, runner, monkeypatch):
    """The interpolated frames' floors, ceilings and kinds of trace come from every frame of
    the command: frames redone by --resume (or made in several batches) are the
    uninterrupted run's, bit for bit, though the frames redone alone would put some
    direction on another trace (the bounded one, where the whole day's low sun beside it
    takes the sweep)."""
    from demshade import sunhours as sh

    from conftest import rough_terrain, write_tif

    z = (rough_terrain(120, 120, seed=5, relief=1000.0) + 300.0).astype("float32")
    dem = write_tif(tmp_path / "dem.tif", z)  # UTM 12N, 30 m
    when = ["--date", "2026-03-20", "--from", "06:00", "--to", "18:00", "--every", "20min",
            "--tz", "-07:00"]
    args = ["animate", dem, *when, "--dtype", "float32", "-q"]
    whole = tmp_path / "whole"
    res = runner.invoke(cli, [*args, "-o", str(whole)])
    assert res.exit_code == 0, res.output
    names = sorted(os.listdir(whole))
    want = {n: _read(whole / n) for n in names}
    frames = anim.sun_path(dem, *when[1::2])
    assert len(frames) == len(names) == 37
    # the frames to redo: those over 20 deg beside a direction whose floor, over the whole
    # day, is under 20 deg (the sweep's) and over it for them alone (the bounded trace's)
    path = sh.SunPath([f.azimuth for f in frames], [f.altitude for f in frames], 1.0, 1)
    lit = dict(path.lit_steps(0.533, 10)[0])
    every = sh.clamps(list(lit.values()), 48)
    low = math.tan(math.radians(sh.SWEEP_BELOW))
    redo = [k for k, ls in lit.items() if frames[k].altitude > sh.SWEEP_BELOW and any(
        every[j][0] < low for j in sh.directions_of([ls], 48))]
    redo = sorted(set(redo[:3] + redo[-3:]))
    alone = sh.clamps([lit[k] for k in redo], 48)
    assert any(every[j][0] < low <= alone[j][0] for j in alone)
    for k in redo:
        os.remove(whole / names[k])
    res = runner.invoke(cli, [*args, "-o", str(whole), "--resume", "-v"])
    assert res.exit_code == 0 and f"{len(names) - len(redo)} kept" in res.output, res.output
    for n in names:
        np.testing.assert_array_equal(_read(whole / n).view(np.uint32), want[n].view(np.uint32))
    # made in batches of a few frames (a tight --memory-limit): the same frames
    monkeypatch.setattr(anim._FramePass, "frame_mb", lambda self: 1e9)
    batches = tmp_path / "batches"
    res = runner.invoke(cli, [*args, "-o", str(batches)])
    assert res.exit_code == 0, res.output
    for n in names:
        np.testing.assert_array_equal(_read(batches / n).view(np.uint32),
                                      want[n].view(np.uint32))
