"""The write side's edges found by a hostile tester (#12): a reader closing the pipe part way,
COG options that reproject, stdout failing after the raster was written, symlinked outputs,
and messages that named demshade's temporary files or blamed the user for its defaults.

Every case checks what the user sees (exit code, one line) and what is left on disk.
"""

import os
import re
import subprocess
import sys

import numpy as np
import pytest
import rasterio

from demshade import api, writing
from demshade.cli.main import cli

from conftest import rough_terrain, write_tif

#: what a temporary name of demshade's looks like in a message
TEMP_NAME = re.compile(r"[0-9a-f]{8}-[0-9a-f]{4}-|vsimem|demshade-check|\.demshade-")


def _one_line(text):
    lines = [ln for ln in text.strip().splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in text and "Exception ignored" not in text, text
    return lines[0]


def _cli(*args, env=None, **kw):
    return subprocess.run([sys.executable, "-m", "demshade.cli", *map(str, args)],
                          stderr=subprocess.PIPE, env=env, timeout=120, **kw)


@pytest.fixture
def work(tmp_path):
    d = tmp_path / "w"
    d.mkdir()
    dem = write_tif(d / "dem.tif", rough_terrain(40, 40, seed=1).astype("float32"),
                    crs="EPSG:32718")
    return d, dem


def _grid(path):
    with rasterio.open(path) as ds:
        return ds.crs, ds.transform, ds.shape


# -- 1. a reader that closes the pipe part way --------------------------------------------

def test_a_reader_closing_the_pipe_mid_raster_is_exit_1(tmp_path):
    """``shade -o - | head -c 10`` with a raster larger than the pipe's buffer: Python's
    buffered write returned the short count without an error, and the run exited 0 with
    the raster lost."""
    dem = write_tif(tmp_path / "dem.tif", rough_terrain(200, 200, seed=2).astype("float32"))
    tmpdir = tmp_path / "tmp"
    tmpdir.mkdir()
    # uncompressed: 160 kB, well over a pipe's 64 KiB, so the write is cut short mid-way
    proc = subprocess.Popen([sys.executable, "-m", "demshade.cli", "shade", str(dem), "-o", "-",
                             "--co", "COMPRESS=NONE"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, env=dict(os.environ, TMPDIR=str(tmpdir)))
    head = proc.stdout.read(10)  # like head -c 10: then the reader goes away
    proc.stdout.close()
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 1, err
    assert head[:2] in (b"II", b"MM")  # the raster had started to flow
    line = _one_line(err)
    assert "stdout" in line and "Broken pipe" in line and "reader closed the pipe" in line, line
    assert os.listdir(tmpdir) == []  # the stdout temporary file is gone


def test_write_stdout_writes_everything_or_raises(monkeypatch):
    """Short writes are continued; a write that takes nothing is an error, never a loss."""
    r, w = os.pipe()
    got = []
    real = os.write
    monkeypatch.setattr(os, "write", lambda fd, b: real(fd, bytes(b[:3])))  # 3 bytes a call
    monkeypatch.setattr(sys, "stdout", open(w, "w", closefd=False))
    writing.write_stdout(b"0123456789")
    os.close(w)
    while chunk := os.read(r, 100):
        got.append(chunk)
    os.close(r)
    assert b"".join(got) == b"0123456789"
    monkeypatch.setattr(os, "write", lambda fd, b: 0)
    with pytest.raises(OSError):
        writing.write_stdout(b"x")


# -- 2. creation options that change the grid ----------------------------------------------

@pytest.mark.parametrize("co,key", [
    ("TILING_SCHEME=GoogleMapsCompatible", "TILING_SCHEME"),
    ("TARGET_SRS=EPSG:4326", "TARGET_SRS"),
    ("RES=60", "RES"),
    ("EXTENT=0,0,100,100", "EXTENT"),
    ("ZOOM_LEVEL=10", "ZOOM_LEVEL"),
])
def test_cog_options_that_change_the_grid_are_refused_before_work(runner, work, monkeypatch,
                                                                 co, key):
    """``--cog --co TILING_SCHEME=GoogleMapsCompatible`` wrote an EPSG:3857 1024 x 1024 raster
    for an EPSG:32718 input, exit 0 (the repro's first line)."""
    d, dem = work
    calls = []
    real = api.plan_sized
    monkeypatch.setattr(api, "plan_sized", lambda *a, **k: calls.append(1) or real(*a, **k))
    r = runner.invoke(cli, ["shade", dem, "-o", str(d / "o.tif"), "--cog", "--co", co,
                            "--overwrite"])
    assert r.exit_code == 1, r.output
    line = _one_line(r.output)
    assert f"--co {key}=" in line and "input's grid" in line and "o.tif" in line, line
    assert not calls and sorted(os.listdir(d)) == ["dem.tif"]


def test_the_default_tiling_scheme_keeps_the_grid(runner, work):
    d, dem = work
    r = runner.invoke(cli, ["shade", dem, "-o", str(d / "o.tif"), "--cog", "--co",
                            "TILING_SCHEME=CUSTOM"])
    assert r.exit_code == 0, r.output
    assert _grid(d / "o.tif") == _grid(dem)


def test_the_dry_run_catches_an_option_that_changes_the_grid(runner, work, monkeypatch):
    """Without the list of known options, check_creation's dry run reads its COG back and
    sees the grid changed: refused before any work."""
    d, dem = work
    monkeypatch.setattr(writing, "grid_changing_option", lambda cog: None)
    calls = []
    real = api.plan_sized
    monkeypatch.setattr(api, "plan_sized", lambda *a, **k: calls.append(1) or real(*a, **k))
    r = runner.invoke(cli, ["shade", dem, "-o", str(d / "o.tif"), "--cog", "--co",
                            "TILING_SCHEME=GoogleMapsCompatible"])
    assert r.exit_code == 1 and "change the output's grid" in _one_line(r.output), r.output
    assert not calls and sorted(os.listdir(d)) == ["dem.tif"]


def test_the_safety_net_refuses_a_written_raster_on_another_grid(runner, work, monkeypatch):
    """With every check before work bypassed, the finished file is read back before it is
    published: another grid is an OutputError, nothing published, no temporary left."""
    d, dem = work
    (d / "o.tif").write_bytes(b"keep me")
    monkeypatch.setattr(writing, "grid_changing_option", lambda cog: None)
    monkeypatch.setattr(writing, "check_creation", lambda *a, **k: None)
    r = runner.invoke(cli, ["shade", dem, "-o", str(d / "o.tif"), "--cog", "--co",
                            "TILING_SCHEME=GoogleMapsCompatible", "--overwrite"])
    assert r.exit_code == 1, r.output
    line = _one_line(r.output)
    assert "does not have the input's grid" in line and "EPSG:3857" in line, line
    assert sorted(os.listdir(d)) == ["dem.tif", "o.tif"]
    assert (d / "o.tif").read_bytes() == b"keep me"


def test_the_safety_net_compares_crs_transform_and_shape(tmp_path):
    path = write_tif(tmp_path / "g.tif", np.zeros((5, 7), "float32"), crs="EPSG:32718")
    crs, t, shape = _grid(path)
    assert writing.grid_mismatch(path, crs, t, shape) is None
    assert "cells" in writing.grid_mismatch(path, crs, t, (5, 8))
    assert "CRS" in writing.grid_mismatch(path, rasterio.crs.CRS.from_epsg(4326), t, shape)
    assert "CRS" in writing.grid_mismatch(path, None, t, shape)
    assert "geotransform" in writing.grid_mismatch(path, crs, t * t.translation(0.5, 0), shape)


@pytest.mark.parametrize("co", ["PROFILE=BASELINE", "TFW=YES"])
def test_options_that_move_georeferencing_to_a_sidecar_are_refused(runner, work, co):
    """PROFILE=BASELINE wrote a GeoTIFF without its CRS (exit 0) and TFW=YES a world file
    under the temporary name, left behind."""
    d, dem = work
    r = runner.invoke(cli, ["shade", dem, "-o", str(d / "o.tif"), "--co", co])
    assert r.exit_code == 1 and "sidecar" in _one_line(r.output), r.output
    assert sorted(os.listdir(d)) == ["dem.tif"]


# -- 3. stdout failing after the raster was written -----------------------------------------

def test_json_summary_to_a_full_stdout_says_the_raster_was_written(work):
    """Decided: a stdout that is closed (``>&-``) is refused before any work (see
    test_write_guard's closed-stdout test); one that fails only when written to
    (``>/dev/full``, a reader that left) cannot be seen before, so the raster is kept,
    the run exits 1 and its one line says the raster was written but not the summary."""
    d, dem = work
    out = d / "o.tif"
    with open("/dev/full", "w") as full:
        proc = _cli("shade", dem, "-o", out, "--json", stdout=full)
    line = _one_line(proc.stderr.decode())
    assert proc.returncode == 1
    assert line.endswith(f"{out}: written, but cannot write the JSON summary to stdout (No space "
                         "left on device); stdout is closed or cannot take it"), line
    assert _grid(out) == _grid(dem) and sorted(os.listdir(d)) == ["dem.tif", "o.tif"]


# -- 4. symlinked outputs -------------------------------------------------------------------

def test_a_symlinked_output_is_written_through_the_link(runner, work):
    d, dem = work
    (d / "target.tif").write_bytes(b"old")
    os.symlink("target.tif", d / "link.tif")
    os.symlink("missing.tif", d / "dangling.tif")
    for name in ("link.tif", "dangling.tif"):  # without --overwrite: the link exists
        r = runner.invoke(cli, ["shade", dem, "-o", str(d / name)])
        assert r.exit_code == 1 and "already exists" in _one_line(r.output), r.output
    assert (d / "target.tif").read_bytes() == b"old" and not (d / "missing.tif").exists()
    for name, target in (("link.tif", "target.tif"), ("dangling.tif", "missing.tif")):
        r = runner.invoke(cli, ["shade", dem, "-o", str(d / name), "--overwrite"])
        assert r.exit_code == 0, r.output
        assert os.path.islink(d / name) and os.readlink(d / name) == target  # the link stays
        assert _grid(d / target) == _grid(dem)  # and its target has the raster
    assert sorted(os.listdir(d)) == ["dangling.tif", "dem.tif", "link.tif", "missing.tif",
                                     "target.tif"]


def test_a_symlink_to_the_input_or_into_a_missing_folder_is_refused(runner, work):
    d, dem = work
    os.symlink("dem.tif", d / "alias.tif")
    os.symlink("nowhere/x.tif", d / "deep.tif")
    r = runner.invoke(cli, ["shade", dem, "-o", str(d / "alias.tif"), "--overwrite"])
    assert r.exit_code == 1 and "is the input" in _one_line(r.output), r.output
    r = runner.invoke(cli, ["shade", dem, "-o", str(d / "deep.tif"), "--overwrite"])
    assert r.exit_code == 1 and "does not exist" in _one_line(r.output), r.output
    assert sorted(os.listdir(d)) == ["alias.tif", "deep.tif", "dem.tif"]


# -- 5. messages: the user's path, the user's options ---------------------------------------

@pytest.mark.parametrize("args", [
    ["--co", "PHOTOMETRIC=YCBCR"],
    ["--cog", "--dtype", "uint8", "--co", "PREDICTOR=FLOATING_POINT"],
    ["--dtype", "uint8", "--co", "PREDICTOR=3"],
])
def test_creation_errors_name_the_output_not_a_temporary_file(runner, work, args):
    d, dem = work
    r = runner.invoke(cli, ["shade", dem, "-o", str(d / "o.tif"), *args])
    assert r.exit_code == 1, r.output
    line = _one_line(r.output)
    assert str(d / "o.tif") in line and not TEMP_NAME.search(line), line


def test_scrub_drops_and_replaces_temporary_names():
    u = "0d70ead0-a9f9-40b7-ab4d-30cd58b99e3f"
    assert writing.scrub(f"{u}.tif: PHOTOMETRIC=YCBCR bad", "o.tif") == "PHOTOMETRIC=YCBCR bad"
    assert writing.scrub(f"/vsimem/{u}/{u}.tif: x", "o.tif") == "x"
    assert writing.scrub("can't open /d/.o.tif.demshade-vm-12-ab_cd123.part now",
                         "o.tif") == "can't open o.tif now"
    assert writing.scrub("Free disk space is 0 bytes", "o.tif") == "Free disk space is 0 bytes"


def test_nbits_that_would_wrap_uint8_values_is_refused_by_its_own_name(runner, work):
    """``--dtype uint8 --co NBITS=4`` failed on demshade's default PREDICTOR=2 while asking the
    user to fix their --co; without it, GDAL keeps 4 bits of 0..254 (exit 0, wrong). It is
    refused for what it does."""
    d, dem = work
    r = runner.invoke(cli, ["shade", dem, "-o", str(d / "o.tif"), "--dtype", "uint8", "--co",
                            "NBITS=4"])
    assert r.exit_code == 1, r.output
    line = _one_line(r.output)
    assert "NBITS=4" in line and "PREDICTOR" not in line, line
    r = runner.invoke(cli, ["shade", dem, "-o", str(d / "o.tif"), "--dtype", "uint8", "--co",
                            "NBITS=8"])
    assert r.exit_code == 0, r.output


def test_the_users_options_win_over_demshades_predictor():
    from demshade.grid import Grid

    grid = Grid(rasterio.transform.from_origin(0, 0, 1, 1), None, (300, 300), None)
    assert writing.output_profile(grid, "uint8", 255)["predictor"] == "2"
    for user in ({"nbits": "8"}, {"compress": "JPEG"}, {"compress": "LERC"}):
        assert "predictor" not in writing.output_profile(grid, "uint8", 255, user)
        assert "predictor" not in writing._cog_options(user, "uint8")
    assert writing.output_profile(grid, "uint8", 255, {"predictor": "1"})["predictor"] == "1"
