"""animate --date: frames from interpolated horizons against per-frame shade passes.

For each DEM and date: the sun's path from ``--from`` to ``--to`` (local mean solar time,
the DEM centre's longitude / 15 hours from UTC) every ``--every``; the frames made by
per-frame passes (``animate`` as before: one ``shade`` pass per distinct azimuth, the
``--quality`` asked, ``default`` unless given) and by the interpolated path
(``directions=N``: sun hours' horizons traced once, each frame counted against them).
Reports the CPU seconds of each (this process: ``time.process_time``, ``workers``
threads) and their wall seconds, and the error of the interpolated frames, float32, over valid cells: mean
absolute intensity difference (0..1) over all frames, the share of cells that differ,
the worst frame's mean and share, and the frames summed as sun hours sums its steps
(minutes of sun over the frames' span, mean absolute difference over cells).

    python bench/animate.py                                     # sample_data, 21 June, 21 Dec
    python bench/animate.py --dems /tmp/w/rug1000.tif --dates 2026-12-21 --directions 48
"""

import argparse
import datetime as dt
import pathlib
import sys
import tempfile
import time

import numpy as np
import rasterio
import rasterio.warp

HERE = pathlib.Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from demshade import animate as anim  # noqa: E402

SAMPLE = HERE.parent / "sample_data"
DEMS = [str(SAMPLE / n) for n in ("jacksboro_srtm3.tif", "rmnp_dem.tif",
                                  "storml_elev_filled.tif")]


def frames_of(dem, date, start, stop, every):
    with rasterio.open(dem) as ds:
        x, y = ds.transform * (ds.width / 2, ds.height / 2)
        lon = rasterio.warp.transform(ds.crs, "EPSG:4326", [x], [y])[0][0]
    minutes = round(lon / 15.0 * 60.0)
    sign = "+" if minutes >= 0 else "-"
    tz = f"{sign}{abs(minutes) // 60:02d}:{abs(minutes) % 60:02d}"
    return anim.sun_path(dem, date, start, stop, every, tz)


def run(dem, frames, folder, workers, **kw):
    t = time.process_time()
    w = time.perf_counter()
    out = anim.animate(dem, folder, frames, workers=workers, dtype="float32", overwrite=True,
                       **kw)
    cpu, wall = time.process_time() - t, time.perf_counter() - w
    stack = []
    for p in out["frames"]:
        with rasterio.open(p) as ds:
            a = ds.read(1, masked=True).astype(np.float64)
            stack.append(a.filled(np.nan))
    return cpu, wall, np.stack(stack), out["passes"]


def parse_minutes(every):
    return anim.parse_every(every).total_seconds() / 60.0


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dems", default=",".join(DEMS))
    ap.add_argument("--dates", default="2026-06-21,2026-12-21")
    ap.add_argument("--from", dest="start", default="05:00")
    ap.add_argument("--to", dest="stop", default="21:00")
    ap.add_argument("--every", default="10min")
    ap.add_argument("--directions", type=int, default=48)
    ap.add_argument("--quality", default="default")
    ap.add_argument("-j", "--workers", type=int, default=1)
    a = ap.parse_args()
    print("| DEM | date | frames (lit) | per-frame CPU s (wall) | interpolated CPU s (wall) "
          "| speed-up (CPU) | mean abs "
          "| cells differing | worst frame: mean abs | worst frame: cells differing "
          "| sun min/day: mean abs |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for dem in a.dems.split(","):
        for date in a.dates.split(","):
            frames = frames_of(dem, date, a.start, a.stop, a.every)
            lit = sum(f.altitude + 0.2665 > 0 for f in frames)
            with tempfile.TemporaryDirectory() as tmp:
                # warm: every kernel loaded from Numba's cache before either is timed
                lit_frames = [f for f in frames if f.altitude > 5][:2]
                run(dem, lit_frames, f"{tmp}/w0", a.workers, quality=a.quality)
                run(dem, lit_frames, f"{tmp}/w1", a.workers, directions=a.directions)
                c0, w0, exact, p0 = run(dem, frames, f"{tmp}/e", a.workers, quality=a.quality)
                c1, w1, interp, p1 = run(dem, frames, f"{tmp}/i", a.workers,
                                         directions=a.directions)
            ok = ~np.isnan(exact)
            assert np.array_equal(ok, ~np.isnan(interp))
            d = np.abs(exact - interp)
            per = [float(np.mean(d[k][ok[k]])) for k in range(len(frames))]
            share = [float(np.mean(d[k][ok[k]] > 0)) for k in range(len(frames))]
            # the frames as sun hours' steps: minutes of sun over the frames' span
            minutes = parse_minutes(a.every) * np.abs(np.sum(interp - exact, axis=0))[ok[0]]
            print(f"| {pathlib.Path(dem).name} | {date} | {len(frames)} ({lit}) "
                  f"| {c0:.2f} ({w0:.2f}) | {c1:.2f} ({w1:.2f}) | {c0 / c1:.2f}x "
                  f"| {np.mean(d[ok]):.4f} "
                  f"| {np.mean(d[ok] > 0) * 100:.2f} % | {max(per):.4f} "
                  f"| {max(share) * 100:.1f} % | {np.mean(minutes):.2f} |", flush=True)
    print(f"\n({dt.date.today()}; --every {a.every} from {a.start} to {a.stop} local mean "
          f"solar time, {a.directions} directions, per-frame --quality {a.quality}, "
          f"{a.workers} worker(s); CPU seconds of this process, wall seconds in brackets; "
          f"errors of the float32 frames over valid cells)")


if __name__ == "__main__":
    main()
