"""Sun hours and horizons: the speed/accuracy trade, and GRASS r.sun / r.horizon beside it.

For each real DEM of ../shared/data and each date, in one run:

* demshade ``sunhours --quality exact`` (one horizon per 10-minute step) is the reference;
  the interpolated path with N directions is timed and its error, in minutes of sun per
  day, taken against it (mean absolute, 99th percentile and largest, over valid cells);
* one single-sun ``shade`` run (sun 315 / 30, the README's bench sun) gives the unit of
  cost: each sun-hours time is also given as that many shade runs;
* where GRASS is installed (Debian's ``grass-core``; ``grass`` on the PATH), on the same
  DEM: ``r.sun`` day mode, ``step=0.1666`` (10 minutes), ``insol_time`` with its own
  shadowing (``r.slope.aspect`` slope and aspect given), and ``r.horizon`` in 48
  directions (radians, as ``r.sun horizon_basename=`` reads them) against ``demshade
  horizon --directions 48``, and ``r.sun`` on those horizons; times and differences;
  plus a plain at the same place, where only the sun's path differs.

Everything runs on one thread (demshade ``workers=1``, r.sun ``nprocs=1``), on the
2-core bench machine: timings are wall-clock seconds.

    python bench/sunhours.py                       # all four DEMs, 21 June and 21 December
    python bench/sunhours.py --dems rmnp_dem.tif --dates 2026-06-21 --directions 16,48
    python bench/sunhours.py --no-grass -o /tmp/sunhours.md
    python bench/sunhours.py --mosaic 2000         # + a day on exploradores mirrored to 2000^2
    python bench/sunhours.py --only-ranges --range-dems /tmp/w/rug1000.tif -o /tmp/r.md
    python bench/sunhours.py --cost 1000,2000       # a day against shade runs and r.sun

Date ranges (``--ranges 1,7,30`` days from ``--range-start``, on ``--range-dems``): CPU
seconds of one ``sunhours --date .. --to ..`` run (each direction traced once for all
the days, per kind of trace), and of the same days traced day by day (one day a pass:
the traces of a run before issue #16's "horizons once"; same output bits, checked).
"""

import argparse
import datetime as dt
import os
import pathlib
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np
import rasterio

HERE = pathlib.Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))

import demshade  # noqa: E402
from demshade.horizon_angles import horizons_file  # noqa: E402
from demshade.sunhours import sun_hours_file  # noqa: E402

SHARED = HERE.parent.parent / "shared" / "data"
DEMS = ["rmnp_dem.tif", "storml_elev_filled.tif", "exploradores_aster_dem.tif",
        "jacksboro_srtm3.tif"]
DIRECTIONS = [16, 32, 48, 64, 96]


def read(path):
    with rasterio.open(path) as ds:
        return ds.read(1, masked=True).astype("float64").filled(np.nan)


def timed(fn, *a, **kw):
    t = time.perf_counter()
    out = fn(*a, **kw)
    return out, time.perf_counter() - t


def errors(a, b):
    """Minutes per day: mean |a - b|, 99th percentile, largest, mean a - b (valid cells)."""
    d = (a - b) * 60.0
    d = d[np.isfinite(d)]
    e = np.abs(d)
    return float(e.mean()), float(np.percentile(e, 99)), float(e.max()), float(d.mean())


def sun_runs(dem, date, work, ns):
    """The exact path, each N, and one shade run; returns rows and the exact array."""
    ref = os.path.join(work, "exact.tif")
    _, t_exact = timed(sun_hours_file, dem, ref, date=date, quality="exact", workers=1,
                       overwrite=True)
    exact = read(ref)
    shade_out = os.path.join(work, "shade.tif")
    _, t_shade = timed(demshade.shade_file, dem, shade_out, azimuth=315, altitude=30,
                       workers=1, overwrite=True)
    rows = [("exact (one horizon per step)", t_exact, None)]
    for n in ns:
        out = os.path.join(work, f"n{n}.tif")
        _, t = timed(sun_hours_file, dem, out, date=date, directions=n, workers=1,
                     overwrite=True)
        rows.append((f"{n} directions", t, errors(read(out), exact)))
    return rows, t_shade, exact


GRASS_SCRIPT = """set -e
stamp() {{ date +%s.%N; }}
r.in.gdal -o input={dem} output=dem --quiet --overwrite
g.region raster=dem
r.slope.aspect elevation=dem slope=slope aspect=aspect --quiet --overwrite
a=$(stamp)
r.sun elevation=dem slope=slope aspect=aspect day={day} step=0.1666 insol_time=insol \
  nprocs=1 --quiet --overwrite
b=$(stamp)
r.out.gdal -c input=insol output={work}/grass_insol.tif type=Float32 --quiet --overwrite
if [ {only_sun} = 1 ]; then echo "TIMES $a $b $b $b"; exit 0; fi
r.horizon elevation=dem step={hstep} output=hor --quiet --overwrite
c=$(stamp)
r.sun elevation=dem slope=slope aspect=aspect day={day} step=0.1666 insol_time=insol_h \
  horizon_basename=hor horizon_step={hstep} nprocs=1 --quiet --overwrite
d=$(stamp)
echo "TIMES $a $b $c $d"
r.out.gdal -c input=insol_h output={work}/grass_insol_h.tif type=Float32 --quiet --overwrite
for m in $(g.list raster pattern='hor_*'); do
  r.out.gdal -c input=$m output={work}/grass_$m.tif type=Float32 --quiet --overwrite
done
"""


def grass_runs(dem, date, work, hdirs=48, only_sun=False):
    """r.sun (own shadows), r.horizon and r.sun on its horizons: times and outputs
    (``only_sun``: r.sun alone)."""
    with rasterio.open(dem) as ds:
        crs = ds.crs.to_epsg()
    day = dt.date.fromisoformat(date).timetuple().tm_yday
    script = os.path.join(work, "grass.sh")
    pathlib.Path(script).write_text(GRASS_SCRIPT.format(dem=dem, day=day, hstep=360 / hdirs,
                                                        work=work, only_sun=int(only_sun)))
    r = subprocess.run(["grass", "--tmp-location", f"EPSG:{crs}", "--exec", "bash", script],
                       capture_output=True, text=True)
    line = [x for x in r.stdout.splitlines() if x.startswith("TIMES")]
    if r.returncode or not line:
        raise RuntimeError(f"GRASS failed: {r.stderr[-2000:]}")
    a, b, c, d = (float(x) for x in line[0].split()[1:])
    hor = {}
    for p in pathlib.Path(work).glob("grass_hor_*.tif"):
        # r.horizon: counterclockwise from east; name hor_DDD[_D] in its degrees
        deg = float(p.stem.removeprefix("grass_hor_").replace("_", "."))
        hor[(90.0 - deg) % 360.0] = np.degrees(read(str(p)))  # (radians, as r.sun reads them)
    out = {"r.sun": b - a, "r.horizon": c - b, "r.sun on r.horizon": d - c,
           "insol": read(os.path.join(work, "grass_insol.tif")), "hor": hor}
    if not only_sun:
        out["insol_h"] = read(os.path.join(work, "grass_insol_h.tif"))
    return out


def hours_from_horizons(dem, date, hor, rays=10, sun_diameter=0.533):
    """Sun hours from given horizon rasters (``{azimuth: degrees}``, evenly spaced), by
    demshade's rule: the day's steps (as sunhours), each horizon interpolated in angle
    between the two directions around the sun, floored at 0 (r.horizon's -90 too), the
    step counted by its rays above it."""
    from demshade import reading
    from demshade.sunhours import SunPath, bracket, dates_of, place_of
    with reading.open_dem(dem, None) as d:
        lon, lat, elev, conv = place_of(d, 1.0)
    path = SunPath.over(lon, lat, dates_of(date), "10min", elev, conv)
    azs = sorted(hor)
    n = len(azs)
    ang = [np.maximum(np.nan_to_num(hor[a], nan=0.0), 0.0) for a in azs]
    acc = np.zeros(ang[0].shape)
    for ls in path.lights(sun_diameter, rays)[0]:
        for g in ls.groups[0]:
            k, t = bracket(g.azimuth, n)
            h = (1 - t) * ang[k] + t * ang[(k + 1) % n]
            rays_deg = np.degrees(np.arctan(g.tan_alt))
            acc += path.step_hours * (h[..., None] <= rays_deg).sum(-1) / rays
    return acc


def plain_like(dem, path):
    """A plain at the DEM's elevation and place, same grid."""
    with rasterio.open(dem) as ds:
        prof = ds.profile
        z = ds.read(1, masked=True)
    prof.update(dtype="float32", nodata=None, count=1)
    with rasterio.open(path, "w", **prof) as out:
        out.write(np.full(z.shape, float(np.ma.median(z)), dtype="float32"), 1)
    return path


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dems", default=",".join(DEMS))
    ap.add_argument("--dates", default="2026-06-21,2026-12-21")
    ap.add_argument("--directions", default=",".join(map(str, DIRECTIONS)))
    ap.add_argument("--no-grass", action="store_true")
    ap.add_argument("--mosaic", type=int, default=0,
                    help="also time a day on exploradores mirrored to n x n cells")
    ap.add_argument("--ranges", default="1,7,30", help="date ranges (days) to time")
    ap.add_argument("--range-start", default="2026-12-01")
    ap.add_argument("--range-dems", default="exploradores_aster_dem.tif",
                    help="DEMs (names in ../shared/data, or paths) for the ranges")
    ap.add_argument("--only-ranges", action="store_true", help="time the date ranges only")
    ap.add_argument("--cost", default="",
                    help="sizes n (e.g. 1000,2000): the cost table only, on exploradores "
                         "mirrored to n x n: a day against single-sun shade runs, in the "
                         "process and whole process, and against r.sun")
    ap.add_argument("--cost-grass", default="1000",
                    help="sizes of --cost that r.sun also runs on (one thread; slow)")
    ap.add_argument("--reps", type=int, default=3, help="repeats of each --cost timing")
    ap.add_argument("-o", "--output", default=None,
                    help="default: results/sunhours.md (results/sunhours_cost.md with --cost)")
    args = ap.parse_args()
    if args.cost:
        cost_table(args, args.output or str(HERE / "results" / "sunhours_cost.md"))
        return
    args.output = args.output or str(HERE / "results" / "sunhours.md")
    ranges = range_runs(args) if args.ranges else []
    if args.only_ranges:
        write_ranges(args.output, ranges, os.getloadavg()[0])
        return
    load0 = os.getloadavg()[0]
    ns = [int(x) for x in args.directions.split(",")]
    grass = not args.no_grass and shutil.which("grass") is not None
    trade, peer, hz = [], [], []
    for name in args.dems.split(","):
        dem = str(SHARED / name)
        with rasterio.open(dem) as ds:
            shape = ds.shape
        for date in args.dates.split(","):
            with tempfile.TemporaryDirectory() as work:
                rows, t_shade, exact = sun_runs(dem, date, work, ns)
                for label, t, err in rows:
                    trade.append((name, f"{shape[0]}x{shape[1]}", date, label, t, t / t_shade,
                                  err, float(np.nanmean(exact))))
                print(name, date, "done", flush=True)
                if not grass:
                    continue
                g = grass_runs(dem, date, work)
                n48 = os.path.join(work, "n48.tif")
                if not os.path.exists(n48):
                    sun_hours_file(dem, n48, date=date, workers=1, overwrite=True)
                ours = read(n48)
                plain = plain_like(dem, os.path.join(work, "plain.tif"))
                sun_hours_file(plain, os.path.join(work, "plain_sun.tif"), date=date, workers=1)
                os.mkdir(os.path.join(work, "plain"))
                gp = grass_runs(plain, date, os.path.join(work, "plain"), only_sun=True)["insol"]
                valid = np.isfinite(g["insol"]) & np.isfinite(ours)
                via = hours_from_horizons(dem, date, g["hor"])
                via = np.where(valid, via, np.nan)
                t_ours = [t for label, t, _ in rows if label == "48 directions"]
                peer.append((name, date, g["r.sun"], g["r.horizon"] + g["r.sun on r.horizon"],
                             t_ours[0] if t_ours else None,
                             errors(np.where(valid, ours, np.nan), g["insol"]),
                             errors(np.where(valid, ours, np.nan), g["insol_h"]),
                             float(np.nanmedian(read(os.path.join(work, "plain_sun.tif")))),
                             float(np.nanmedian(gp)),
                             errors(np.where(valid, ours, np.nan), via), errors(via, g["insol"])))
                if date == args.dates.split(",")[0]:
                    hout = os.path.join(work, "h48.tif")
                    _, th = timed(horizons_file, dem, hout, directions=48, workers=1)
                    with rasterio.open(hout) as ds:
                        ha = ds.read(masked=True).astype("float64").filled(np.nan)
                        azs = [float(a) for a in ds.tags()["DEMSHADE_AZIMUTHS"].split(",")]
                    diffs, edge = [], []
                    for k, az in enumerate(azs):
                        gh = g["hor"].get(round(az, 6) % 360.0)
                        if gh is None:
                            continue
                        # r.horizon reports -90 where its first sample is off the raster
                        # (demshade: the last patch's own slope, or the floor 0), and angles
                        # under 0 (demshade's floor): compared above 0, its -90s apart
                        ok = gh > -89.9
                        diffs.append((ha[k] - np.maximum(gh, 0.0))[ok])
                        edge.append(np.mean(~ok[np.isfinite(ha[k])]))
                    d = np.concatenate([x[np.isfinite(x)] for x in diffs])
                    hz.append((name, th, g["r.horizon"], float(np.mean(np.abs(d))),
                               float(np.mean(d)), float(np.percentile(np.abs(d), 99)),
                               len(diffs), 100.0 * float(np.mean(edge))))
    mosaic = None
    if args.mosaic:
        n = args.mosaic
        with tempfile.TemporaryDirectory() as work:
            path = write_mosaic(n, work)
            _, t_day = timed(sun_hours_file, path, os.path.join(work, "s.tif"),
                             date="2026-12-21", workers=2)
            _, t_sh = timed(demshade.shade_file, path, os.path.join(work, "sh.tif"),
                            azimuth=315, altitude=30, workers=2)
            mosaic = (n, t_day, t_sh)
    write(args.output, trade, peer, hz, mosaic, ns, (load0, os.getloadavg()[0]))
    if ranges:
        with open(args.output, "a") as f:
            f.write("\n" + "\n".join(range_lines(ranges)) + "\n")


def write_mosaic(n, work):
    """exploradores mirrored to ``n x n`` (bench/speed.py's mosaic) as a float32 GeoTIFF of
    256^2 tiles on its grid, in ``work``; returns its path."""
    from speed import mosaic_dem

    with rasterio.open(SHARED / "exploradores_aster_dem.tif") as ds:
        prof = ds.profile
    prof.update(width=n, height=n, dtype="float32", nodata=None, count=1,
                tiled=True, blockxsize=256, blockysize=256)
    path = os.path.join(work, "mosaic.tif")
    with rasterio.open(path, "w", **prof) as out:
        out.write(mosaic_dem("exploradores_aster_dem.tif", n), 1)
    return path


def best_of(reps, fn, *a, **kw):
    """The fewest wall seconds (and that run's CPU seconds) of ``reps`` calls."""
    best = None
    for _ in range(reps):
        t, c = time.perf_counter(), time.process_time()
        fn(*a, **kw)
        w, cpu = time.perf_counter() - t, time.process_time() - c
        if best is None or w < best[0]:
            best = (w, cpu)
    return best


def cli_seconds(reps, *argv):
    """The fewest wall seconds of ``reps`` whole ``demshade`` processes."""
    return min(timed(subprocess.run, [sys.executable, "-m", "demshade", *argv, "-q"],
                     check=True)[1] for _ in range(reps))


def cost_table(args, output):
    """A day (21 December, the default path) against single-sun shade runs (315 / 30) on
    exploradores mirrored to n x n: in the process (warm; 1 and 2 workers) and whole
    process (the CLI, default workers), best of ``--reps``; r.sun (one thread) on the
    ``--cost-grass`` sizes."""
    grass = shutil.which("grass") is not None
    rows = []
    for n in (int(x) for x in args.cost.split(",")):
        with tempfile.TemporaryDirectory() as work:
            path = write_mosaic(n, work)
            day, sh = os.path.join(work, "day.tif"), os.path.join(work, "sh.tif")
            row = {"n": n}
            for w in (1, 2):
                sun_hours_file(path, day, date="2026-12-21", workers=w, overwrite=True)
                row[f"day{w}"] = best_of(args.reps, sun_hours_file, path, day,
                                         date="2026-12-21", workers=w, overwrite=True)
                row[f"shade{w}"] = best_of(args.reps, demshade.shade_file, path, sh,
                                           azimuth=315, altitude=30, workers=w,
                                           overwrite=True)
            row["cli_day"] = cli_seconds(args.reps, "sunhours", path, "-o", day, "--date",
                                         "2026-12-21", "--overwrite")
            row["cli_shade"] = cli_seconds(args.reps, "shade", path, "-o", sh, "--azimuth",
                                           "315", "--altitude", "30", "--overwrite")
            if grass and str(n) in args.cost_grass.split(","):
                row["r.sun"] = grass_runs(path, "2026-12-21", work, only_sun=True)["r.sun"]
            rows.append(row)
            print(row, flush=True)
    lines = ["# Sun hours: what a day costs (bench/sunhours.py --cost)", "",
             "exploradores_aster_dem mirrored to n x n (30 m UTM cells, 3.6 km of relief), "
             "21 December (about 46.7 S), the default path (48 directions, 10-minute "
             "steps, 10 rays). In the process: warm, file to file, best of "
             f"{args.reps} (wall s; CPU s in brackets). Whole process: `demshade sunhours` "
             "and `demshade shade --azimuth 315 --altitude 30`, default workers (2 cores). "
             "r.sun: GRASS day mode, step=0.1666, insol_time, nprocs=1, with its own "
             f"shadowing. Load average at the end: {os.getloadavg()[0]:.1f}.", "",
             "| n | day, 1 worker | shade, 1 worker | shade runs | day, 2 workers | "
             "shade, 2 workers | shade runs | whole process: day / shade | shade runs | "
             "r.sun s (1 thread) | r.sun / day (1 worker) |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        rs = r.get("r.sun")
        peer = "| |" if rs is None else f"| {rs:.1f} | {rs / r['day1'][0]:.1f}x |"
        lines.append(
            f"| {r['n']}^2 | {r['day1'][0]:.2f} ({r['day1'][1]:.2f}) | "
            f"{r['shade1'][0]:.3f} | {r['day1'][0] / r['shade1'][0]:.1f} | "
            f"{r['day2'][0]:.2f} ({r['day2'][1]:.2f}) | {r['shade2'][0]:.3f} | "
            f"{r['day2'][0] / r['shade2'][0]:.1f} | {r['cli_day']:.2f} / {r['cli_shade']:.2f} | "
            f"{r['cli_day'] / r['cli_shade']:.1f} {peer}")
    out = pathlib.Path(output)
    out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


def cpu_timed(fn, *a, **kw):
    t = time.process_time()
    out = fn(*a, **kw)
    return out, time.process_time() - t


def range_runs(args):
    """Per DEM and range: CPU s of the run, and of the same days traced day by day."""
    from demshade import sunhours as sh

    rows = []
    start = dt.date.fromisoformat(args.range_start)
    for name in args.range_dems.split(","):
        dem = name if os.path.exists(name) else str(SHARED / name)
        with rasterio.open(dem) as ds:
            shape = ds.shape
        with tempfile.TemporaryDirectory() as work:
            sun_hours_file(dem, os.path.join(work, "warm.tif"), date=str(start), workers=1,
                           every="6h")  # (compiles, reads)
            _, t_shade = cpu_timed(demshade.shade_file, dem, os.path.join(work, "sh.tif"),
                                   azimuth=315, altitude=30, workers=1)
            for days in (int(x) for x in args.ranges.split(",")):
                to = str(start + dt.timedelta(days=days - 1))
                a, b = os.path.join(work, "once.tif"), os.path.join(work, "daily.tif")
                _, t_once = cpu_timed(sun_hours_file, dem, a, date=str(start), to=to,
                                      workers=1, overwrite=True)
                groups = sh.day_groups
                sh.day_groups = lambda uses, room: [[d] for d in range(len(uses))]
                try:
                    _, t_daily = cpu_timed(sun_hours_file, dem, b, date=str(start), to=to,
                                           workers=1, overwrite=True)
                finally:
                    sh.day_groups = groups
                same = np.array_equal(read(a), read(b), equal_nan=True)
                rows.append((os.path.basename(dem), f"{shape[0]}x{shape[1]}", str(start),
                             days, t_once, t_daily, t_shade, same))
                print(rows[-1], flush=True)
    return rows


def range_lines(ranges):
    lines = ["## Date ranges: each direction traced once for all the days", "",
             "CPU seconds, one thread (`sunhours --date START --to ...`, default path, "
             "10-minute steps). Day by day: the same run with one day a pass (each day "
             "traces its own directions: the cost before the traces were shared); same "
             "output, bit for bit. Shade runs: a single-sun `shade` (315 / 30) of the DEM.",
             "", "| DEM | cells | from | days | CPU s | per day | day by day CPU s | speed-up | "
             "shade runs a day | same bits |", "|---|---|---|---|---|---|---|---|---|---|"]
    for name, shape, start, days, t_once, t_daily, t_shade, same in ranges:
        lines.append(f"| {name.removesuffix('.tif')} | {shape} | {start} | {days} | "
                     f"{t_once:.1f} | {t_once / days:.2f} | {t_daily:.1f} | "
                     f"{t_daily / t_once:.1f}x | {t_once / days / t_shade:.1f} | "
                     f"{'yes' if same else 'NO'} |")
    return lines


def write_ranges(path, ranges, load):
    lines = ["# Sun hours over date ranges (bench/sunhours.py --only-ranges)", "",
             f"Load average at the end: {load:.1f} (2 cores; CPU times).", "",
             *range_lines(ranges)]
    pathlib.Path(path).write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


def write(path, trade, peer, hz, mosaic, ns, load):
    lines = ["# Sun hours: speed and accuracy (bench/sunhours.py)", "",
             "One thread (workers=1) on the 2-core bench machine; 10-minute steps, 10 rays, "
             "0.533 deg sun. Error: minutes of sun per day against the exact path, over "
             "valid cells (deterministic). The N-direction rows are the default path "
             "(`sunhours --directions N`). Cost in single-sun `shade` runs (sun 315 / 30) of "
             "the same DEM. Load average at the start and end of the run: "
             f"{load[0]:.1f}, {load[1]:.1f} (on 2 cores: above 2, other jobs shared the "
             "machine and every time is inflated, unevenly; compare times within a row's "
             "DEM and date only).",
             "", "## The trade", "",
             "| DEM | cells | date | mean sun h | path | s | shade runs | mean abs err | p99 | "
             "max | bias |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, shape, date, label, t, runs, err, mean_h in trade:
        e = ("", "", "", "") if err is None else tuple(f"{x:.2f}" for x in err)
        lines.append(f"| {name.removesuffix('.tif')} | {shape} | {date} | {mean_h:.2f} | "
                     f"{label} | {t:.2f} | {runs:.1f} | {e[0]} | {e[1]} | {e[2]} | {e[3]} |")
    lines += ["", "## Worst DEM and date per N (mean abs error, minutes/day)", "",
              "| directions | worst mean abs err | worst p99 | largest | worst cost (shade runs) |",
              "|---|---|---|---|---|"]
    for n in ns:
        sel = [r for r in trade if r[3] == f"{n} directions"]
        if sel:
            lines.append(f"| {n} | {max(r[6][0] for r in sel):.2f} | "
                         f"{max(r[6][1] for r in sel):.1f} | {max(r[6][2] for r in sel):.0f} | "
                         f"{max(r[5] for r in sel):.1f} |")
    if mosaic:
        n, t_day, t_sh = mosaic
        lines += ["", f"A day (21 December, default) on exploradores mirrored to {n}^2, 2 "
                  f"workers: {t_day:.1f} s; one shade run {t_sh:.1f} s: "
                  f"{t_day / t_sh:.1f} shade runs."]
    if peer:
        lines += ["", "## Against GRASS r.sun (insol_time, day mode, step=0.1666 h)", "",
                  "demshade: default (48 directions; a direction whose floor is under 20 "
                  "deg takes its whole horizon from the one-pass sweep, the others the "
                  "bounded exact trace). Differences in minutes per day (mean abs "
                  "/ p99 / max / mean): demshade minus r.sun (its own shadowing), minus r.sun "
                  "on r.horizon's maps, and minus demshade's rule on r.horizon's 48 horizons "
                  "(the same sun, steps and interpolation: only the horizons differ); last, "
                  "that rule minus r.sun (only the sun model and the shadowing differ).", "",
                  "| DEM | date | r.sun s | r.horizon + r.sun s | demshade s | speed-up | "
                  "vs r.sun | vs r.sun on r.horizon | vs r.horizon's horizons | "
                  "r.horizon's horizons vs r.sun | plain: demshade h | plain: r.sun h |",
                  "|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for name, date, t_rsun, t_rh, t_ours, e1, e2, p_ours, p_g, e3, e4 in peer:
            f = lambda e: f"{e[0]:.1f} / {e[1]:.0f} / {e[2]:.0f} / {e[3]:+.1f}"  # noqa: E731
            lines.append(f"| {name.removesuffix('.tif')} | {date} | {t_rsun:.2f} | {t_rh:.2f} | "
                         f"{t_ours:.2f} | {t_rsun / t_ours:.1f}x | {f(e1)} | {f(e2)} | "
                         f"{f(e3)} | {f(e4)} | {p_ours:.3f} | {p_g:.3f} |")
    if hz:
        lines += ["", "## Against GRASS r.horizon (48 directions, degrees)", "",
                  "demshade horizon --directions 48 (exact trace) minus r.horizon floored at 0, "
                  "over every band and valid cell but those r.horizon reports as -90 (share "
                  "given).", "",
                  "| DEM | demshade s | r.horizon s | mean abs diff deg | mean diff deg | p99 |"
                  " bands | % cells at -90 |", "|---|---|---|---|---|---|---|---|"]
        for name, th, tg, mad, md, p99, nb, edge in hz:
            lines.append(f"| {name.removesuffix('.tif')} | {th:.2f} | {tg:.2f} | {mad:.3f} | "
                         f"{md:+.3f} | {p99:.2f} | {nb} | {edge:.2f} |")
    pathlib.Path(path).write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
