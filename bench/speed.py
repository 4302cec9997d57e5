"""Speed, cost exponent and peak memory on synthetic DEMs, against insolation.

Each measurement runs in its own process (so peak RSS is its own): demshade
shades a tiled GeoTIFF file to a GeoTIFF (the CLI's path: windowed reads and
writes), soft shadows with unlimited reach, 10 rays, sun at azimuth 315,
altitude 30. In the same run, the ``insolation`` package's ``shadows``
(Corripio's scanning-line algorithm in Numba, hard shadows, the fastest peer
measured here) shades the same DEM and sun from memory; so does one more
demshade row (``default``, an array in memory, reading not timed), the
like-for-like comparison.

    python bench/speed.py                 # 1000, 2000, 4000
    python bench/speed.py 8000 10012      # bigger sizes
    python bench/speed.py --reference     # adds the per-ray march, maxsearch 100, 2000^2
    python bench/speed.py 10012 --lights 5  # the article's map with five lights
    python bench/speed.py 4000 --azimuth 200  # another sun azimuth (315 is the sweep's best case)
    python bench/speed.py 4000 --altitude 5   # a lower sun (longer shadows)
    python bench/speed.py 4000 --beta 1.6 --relief 4000  # rougher synthetic terrain
    python bench/speed.py 4000 --mosaic exploradores_aster_dem.tif  # real mountains: a DEM
                                          # of ../shared/data mirrored to n x n cells
    python bench/speed.py 1000 2000 4000 8000 --mosaic exploradores_aster_dem.tif --only file
                                          # the cost exponent on rugged terrain (file rows only)

Whole-process rows (#15), each timed as a user runs it, file to file, alternating the tools
``--reps`` times (default 3) in one run; insolation runs whole process too (it reads the
GeoTIFF and writes its shadows uncompressed, as demshade writes them):

    python bench/speed.py 4000 --layouts  # the mosaic (default exploradores) as 256^2 DEFLATE
                                          # tiles and as one-row uncompressed strips, 135/20
                                          # and 315/30: demshade CLI on each, vs insolation
    python bench/speed.py 4000 --against ../old-checkout --reps 7   # another checkout's code
                                          # and this one's, alternating with insolation, on
                                          # the mosaic's DEFLATE tiles (--smooth: the hills)
    python bench/speed.py --rayshader     # issue #15's rayshader case: 2000^2 Gaussian hills,
                                          # float64 strips, --maxsearch 100, whole process,
                                          # against ray_shade's documented 15.3 s
    python bench/speed.py 4000 --api      # smooth hills (10 m, 1.5 km relief), one-row strips:
                                          # demshade.shade(array) in a fresh process vs the CLI
                                          # on the file, curvature on (auto) and off
"""

import json
import os
import pathlib
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = pathlib.Path(__file__).resolve().parent


def fractal_dem(n, seed=0, relief=1500.0, beta=2.2):
    """A seeded fBm-like terrain (spectral synthesis), metres, float32."""
    rng = np.random.default_rng(seed)
    ky = np.fft.fftfreq(n)[:, None]
    kx = np.fft.rfftfreq(n)[None, :]
    k = np.sqrt(kx * kx + ky * ky)
    k[0, 0] = 1.0
    spec = (rng.normal(size=k.shape) + 1j * rng.normal(size=k.shape)) / k ** (beta / 2 + 1)
    spec[0, 0] = 0
    z = np.fft.irfft2(spec, s=(n, n)).astype(np.float32)
    z -= z.min()
    z *= relief / z.max()
    return z


def mosaic_dem(name, n):
    """A real DEM of ../shared/data mirrored (no seams) to ``n x n`` cells, metres, float32.
    Voids are filled from their valid neighbours first, so both tools see the same surface."""
    import rasterio
    with rasterio.open(HERE.parent.parent / "shared" / "data" / name) as ds:
        z = ds.read(1, masked=True).astype("float64").filled(np.nan)
    while np.isnan(z).any():
        p = np.pad(z, 1, mode="edge")
        nb = np.stack([p[1 + dr:p.shape[0] - 1 + dr, 1 + dc:p.shape[1] - 1 + dc]
                       for dr in (-1, 0, 1) for dc in (-1, 0, 1)])
        cnt = np.sum(~np.isnan(nb), axis=0)
        fill = np.nansum(nb, axis=0) / np.maximum(cnt, 1)
        z = np.where(np.isnan(z) & (cnt > 0), fill, z)
    z = z.astype("float32")
    while z.shape[0] < n or z.shape[1] < n:
        z = np.block([[z, z[:, ::-1]], [z[::-1], z[::-1, ::-1]]])
    return np.ascontiguousarray(z[:n, :n])


def hills_dem(n, res=10.0, relief=1500.0, seed=1):
    """Smooth synthetic hills: 40 seeded Gaussian bumps (1.5-6 km wide), ``relief`` metres."""
    rng = np.random.default_rng(seed)
    y, x = (np.arange(n) * res)[:, None], (np.arange(n) * res)[None, :]
    z = np.zeros((n, n))
    for _ in range(40):
        cx, cy = rng.uniform(0, n * res, 2)
        s, h = rng.uniform(1500, 6000), rng.uniform(200, 1000)
        z += h * np.exp(-((x - cx) ** 2) / (2 * s * s)) * np.exp(-((y - cy) ** 2) / (2 * s * s))
    z = (z - z.min()) / (z.max() - z.min()) * relief
    return z.astype(np.float32)


#: GeoTIFF layouts: ``tiled`` as the default bench writes DEMs, ``striped`` as many DEMs are
#: distributed (one-row strips, uncompressed)
LAYOUTS = {"tiled": dict(tiled=True, blockxsize=256, blockysize=256, compress="DEFLATE"),
           "striped": dict(blockysize=1)}


def write_dem(path, z, res=30.0, layout="tiled"):
    import rasterio
    from rasterio.transform import from_origin
    with rasterio.open(path, "w", driver="GTiff", width=z.shape[1], height=z.shape[0], count=1,
                       dtype="float32", crs="EPSG:32612", transform=from_origin(4e5, 5e6, res, res),
                       **LAYOUTS[layout]) as ds:
        ds.write(z, 1)


CHILD = r'''
import json, sys, time, math
import numpy as np
job = json.loads(sys.argv[1])
cpu = None
WARM = ({"lights": job["lights"]} if job.get("lights")
        else {"azimuth": job.get("azimuth", 315), "altitude": job.get("altitude", 30)})
if job["kind"] == "demshade":
    import rasterio, demshade
    with rasterio.open(job["src"]) as ds:  # warm the JIT cache on a corner of this scene
        demshade.shade(ds.read(1, window=((0, 256), (0, 256))).astype(float), cellsize=(30, 30),
                       quality=job["quality"], **WARM)
    t, c = time.perf_counter(), time.process_time()
    kw = ({"lights": job["lights"]} if job.get("lights")
          else {"azimuth": job.get("azimuth", 315), "altitude": job.get("altitude", 30)})
    demshade.shade_file(job["src"], job["dst"], overwrite=True, quality=job["quality"],
                        rays=10, **kw)
    dt, cpu = time.perf_counter() - t, time.process_time() - c
elif job["kind"] == "memory":
    import rasterio, demshade
    with rasterio.open(job["src"]) as ds:
        z = ds.read(1).astype(np.float64)
    demshade.shade(z[:256, :256], cellsize=(30, 30), quality=job["quality"], **WARM)
    kw = ({"lights": job["lights"]} if job.get("lights")
          else {"azimuth": job.get("azimuth", 315), "altitude": job.get("altitude", 30)})
    t = time.perf_counter()
    demshade.shade(z, cellsize=(30, 30), quality=job["quality"], rays=10, **kw)
    dt = time.perf_counter() - t
elif job["kind"] == "reference":
    import rasterio, demshade
    with rasterio.open(job["src"]) as ds:
        z = ds.read(1).astype(float)
    strip = z[1000:1000 + job["strip"]]  # a strip: the full raster would take hours
    demshade.shade(np.zeros((16, 16)), cellsize=(30, 30), method="reference", maxsearch=5)
    t = time.perf_counter()
    demshade.shade(strip, cellsize=(30, 30), azimuth=315, altitude=30, rays=10,
                   method="reference", maxsearch=100)
    dt = (time.perf_counter() - t) * z.shape[0] / job["strip"]
else:
    import rasterio
    from insolation import insolf
    from insolation.shadows import shadows
    with rasterio.open(job["src"]) as ds:
        z = ds.read(1).astype(np.float64)
    sv = insolf.normalvector(90.0 - float(job.get("altitude", 30)),
                             float(job.get("azimuth", 315)))  # zenith = 90 - altitude
    shadows(np.zeros((64, 64)), 30.0, sv)  # warm the JIT
    t, c = time.perf_counter(), time.process_time()
    lit = shadows(z, 30.0, sv)
    dt, cpu = time.perf_counter() - t, time.process_time() - c
    print(json.dumps({"shadowed": float(1.0 - lit.mean())}), file=sys.stderr)
# VmHWM, not ru_maxrss: on Linux ru_maxrss survives exec and would report the forking
# parent's high-water mark
hwm = [l for l in open("/proc/self/status") if l.startswith("VmHWM")][0].split()[1]
print(json.dumps({"seconds": dt, "cpu": cpu, "rss_mb": int(hwm) / 1024}))
'''


#: insolation file to file, whole process: read the GeoTIFF, shade, write uncompressed float32
INSOLATION_FILE = r'''
import json, sys
import numpy as np, rasterio
from insolation import insolf
from insolation.shadows import shadows
job = json.loads(sys.argv[1])
with rasterio.open(job["src"]) as ds:
    z = ds.read(1).astype(np.float64)
    profile = dict(driver="GTiff", width=ds.width, height=ds.height, count=1, dtype="float32",
                   crs=ds.crs, transform=ds.transform)
    res = ds.res[0]
sv = insolf.normalvector(90.0 - float(job["altitude"]), float(job["azimuth"]))
lit = shadows(z, res, sv)
with rasterio.open(job["dst"], "w", **profile) as out:
    out.write(lit.astype(np.float32), 1)
'''

#: demshade.shade on an array, in a fresh process: the first call (what a script pays) and
#: a second one (warm), curvature auto or off
API_CHILD = r'''
import json, sys, time
import numpy as np, rasterio
import demshade
job = json.loads(sys.argv[1])
with rasterio.open(job["src"]) as ds:
    z, res = ds.read(1).astype(np.float64), ds.res[0]
out = {}
for call in ("first", "warm"):
    t, c = time.perf_counter(), time.process_time()
    demshade.shade(z, cellsize=(res, res), azimuth=job["azimuth"], altitude=job["altitude"],
                   curvature=job["curvature"])
    out[call], out[call + "_cpu"] = time.perf_counter() - t, time.process_time() - c
print(json.dumps(out))
'''


def whole_process(cmd, env=None, cwd=None):
    """``(wall seconds, CPU seconds, stdout)`` of one run of ``cmd`` (a fresh process,
    start-up included; CPU = user + system of the process and its threads), or
    ``(None, None, error)``; ``env`` and ``cwd`` as :func:`subprocess.run`'s (``python -m``
    from a checkout imports that checkout first: run another one's elsewhere)."""
    import resource

    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    out = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=cwd)
    dt = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime
    if out.returncode != 0:
        return None, None, (out.stderr.strip().splitlines() or ["failed"])[-1]
    return dt, cpu, out.stdout


def demshade_cli(src, dst, az, alt, *extra):
    return [sys.executable, "-m", "demshade", "shade", src, "-o", dst, "-a", f"{az:g}",
            "-e", f"{alt:g}", "--overwrite", "-q", *extra]


def insolation_file(src, dst, az, alt):
    return [sys.executable, "-c", INSOLATION_FILE,
            json.dumps({"src": src, "dst": dst, "azimuth": az, "altitude": alt})]


def has_insolation():
    return subprocess.run([sys.executable, "-c", "import insolation.shadows"],
                          capture_output=True).returncode == 0


def spread(xs):
    """``median (min-max)`` of seconds, or ``failed``."""
    xs = [x for x in xs if x is not None]
    if not xs:
        return "failed"
    return f"{statistics.median(xs):.2f} ({min(xs):.2f}-{max(xs):.2f})"


def ratios(a, b):
    """Median and range of the per-repetition ratios ``a / b`` (side by side), or n/a."""
    rs = [x / y for x, y in zip(a, b, strict=True) if x is not None and y]
    if not rs:
        return "n/a"
    return f"{statistics.median(rs):.2f} ({min(rs):.2f}-{max(rs):.2f})"


def machine():
    """One line: cores and the load average when the run began (the table's context)."""
    load = os.getloadavg()
    return (f"{os.cpu_count()} cores, load average {load[0]:.1f} / {load[1]:.1f} / "
            f"{load[2]:.1f} (1/5/15 min) at the start")


def layouts(n, mosaic, reps):
    """Rows: the same real-terrain DEM as 256^2 DEFLATE tiles and as one-row uncompressed
    strips, 135/20 and 315/30, demshade's CLI whole process on each against insolation whole
    process on the same file, alternating, ``reps`` times; wall and CPU seconds."""
    ins_ok = has_insolation()
    lines = [f"mosaic {mosaic} mirrored to {n}^2 (30 m cells), whole process, file to file, "
             f"both tools writing uncompressed float32; {reps} alternating repetitions (the "
             "order alternating too), "
             "median (range); CPU = user + system of the process; "
             f"{machine()}", "",
             "| layout | sun | demshade wall s | demshade CPU s | insolation wall s | "
             "insolation CPU s | demshade / insolation, wall | CPU | "
             "striped / tiled (demshade), wall | CPU |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    with tempfile.TemporaryDirectory() as tmp:
        z = mosaic_dem(mosaic, n)
        srcs = {lay: os.path.join(tmp, f"{lay}.tif") for lay in LAYOUTS}
        for lay, src in srcs.items():
            write_dem(src, z, layout=lay)
        del z
        dst = os.path.join(tmp, "out.tif")
        for az, alt in ((135.0, 20.0), (315.0, 30.0)):
            t = {}
            for rep in range(reps):
                order = list(srcs.items()) if rep % 2 == 0 else list(srcs.items())[::-1]
                for lay, src in order:
                    w, c, _ = whole_process(demshade_cli(src, dst, az, alt))
                    t.setdefault(("demshade", lay), []).append(w)
                    t.setdefault(("demshade cpu", lay), []).append(c)
                    if ins_ok:
                        w, c, _ = whole_process(insolation_file(src, dst, az, alt))
                        t.setdefault(("insolation", lay), []).append(w)
                        t.setdefault(("insolation cpu", lay), []).append(c)
            for lay in LAYOUTS:
                d, dc = t["demshade", lay], t["demshade cpu", lay]
                i, ic = t.get(("insolation", lay)), t.get(("insolation cpu", lay))
                vs = (f"{ratios(d, t['demshade', 'tiled'])} | "
                      f"{ratios(dc, t['demshade cpu', 'tiled'])}") if lay == "striped" else " |"
                ins = (f"{spread(i)} | {spread(ic)} | {ratios(d, i)} | {ratios(dc, ic)}"
                       if ins_ok else "not installed | | n/a | n/a")
                lines.append(f"| {lay} | {az:g}/{alt:g} | {spread(d)} | {spread(dc)} | {ins} | "
                             f"{vs} |")
            print(f"{az:g}/{alt:g} done", file=sys.stderr, flush=True)
    return "\n".join(lines), f"speed_layouts_{n}_{mosaic.split('.')[0]}"


def api_vs_cli(n, reps, az=135.0, alt=20.0):
    """Rows: smooth hills (10 m, 1.5 km relief) in one-row strips: ``demshade.shade(array)``
    in a fresh process (its first call, then warm) against the CLI on the file (whole
    process) and insolation (in memory, and whole process), curvature auto (on here) and
    off, alternating ``reps`` times; wall and CPU seconds."""
    ins_ok = has_insolation()
    t = {}

    def add(key, wall, cpu):
        t.setdefault(key, []).append(wall)
        t.setdefault(key + ("cpu",), []).append(cpu)

    with tempfile.TemporaryDirectory() as tmp:
        src, dst = os.path.join(tmp, "hills.tif"), os.path.join(tmp, "out.tif")
        write_dem(src, hills_dem(n), res=10.0, layout="striped")
        for rep in range(reps):
            # the order alternates too: on a loaded machine the first of a pair is not favoured
            for curv in (None, False) if rep % 2 == 0 else (False, None):
                _, _, out = whole_process([sys.executable, "-c", API_CHILD, json.dumps(
                    {"src": src, "azimuth": az, "altitude": alt, "curvature": curv})])
                try:
                    api = json.loads(out.strip().splitlines()[-1])
                except (ValueError, IndexError, AttributeError):
                    api = {}
                for k in ("first", "warm"):
                    add((k, curv), api.get(k), api.get(k + "_cpu"))
                flag = ["--no-curvature"] if curv is False else []
                add(("cli", curv), *whole_process(demshade_cli(src, dst, az, alt, *flag))[:2])
            if ins_ok:
                add(("ins_file",), *whole_process(insolation_file(src, dst, az, alt))[:2])
                ins, _ = run({"kind": "insolation", "src": src, "azimuth": az, "altitude": alt})
                add(("ins_mem",), ins and ins["seconds"], ins and ins["cpu"])
    lines = [f"smooth hills {n}^2 (10 m cells, 1.5 km relief), one-row strips, sun {az:g}/"
             f"{alt:g}; {reps} alternating repetitions (the order alternating too), median (range); "
             f"{machine()}", "",
             "| what | curvature | wall s | CPU s | / insolation, wall | CPU | "
             "curvature on / off, wall | CPU |", "|---|---|---|---|---|---|---|---|"]
    what = {"first": ("demshade.shade(array), first call in a process", "ins_mem"),
            "warm": ("demshade.shade(array), second call (warm)", "ins_mem"),
            "cli": ("demshade shade (CLI), whole process, file to file", "ins_file")}
    for k, (label, ins_key) in what.items():
        for curv in (None, False):
            w, c = t[k, curv], t[k, curv, "cpu"]
            ratio = (f"{ratios(w, t[ins_key,])} | {ratios(c, t[ins_key, 'cpu'])}" if ins_ok
                     else "n/a | n/a")
            on_off = (f"{ratios(t[k, None], t[k, False])} | "
                      f"{ratios(t[k, None, 'cpu'], t[k, False, 'cpu'])}") if curv is None else " |"
            lines.append(f"| {label} | {'auto (on)' if curv is None else 'off'} | {spread(w)} | "
                         f"{spread(c)} | {ratio} | {on_off} |")
    lines.append(f"| API first call / CLI whole process | auto (on) | "
                 f"{ratios(t['first', None], t['cli', None])} | "
                 f"{ratios(t['first', None, 'cpu'], t['cli', None, 'cpu'])} | | | | |")
    if ins_ok:
        lines += [f"| insolation shadows, in memory | | {spread(t['ins_mem',])} | "
                  f"{spread(t['ins_mem', 'cpu'])} | 1 | 1 | | |",
                  f"| insolation, whole process, file to file | | {spread(t['ins_file',])} | "
                  f"{spread(t['ins_file', 'cpu'])} | 1 | 1 | | |"]
    return "\n".join(lines), f"speed_api_{n}"


#: rayshader 0.37.3 ``ray_shade(hm, maxsearch = 100, lambert = FALSE)`` on this 2000^2
#: heightmap (Gaussian hills, 10 m, float64 one-row strips as R writes them), one core, as
#: documented in issue #15 (CRAN is unreachable from this machine, so R is not rerun here)
RAYSHADER_S = 15.3


def rayshader_case(reps, n=2000):
    """Rows: issue #15's rayshader case, ``demshade shade --maxsearch 100`` whole process on
    the 2000^2 float64 striped heightmap at rayshader's default sun (315/45) and demshade's
    (315/20), against the documented 15.3 s; plus a 1-cell run (the fixed cost of any run)."""
    import rasterio
    from rasterio.transform import from_origin

    t = {}
    with tempfile.TemporaryDirectory() as tmp:
        src, dst = os.path.join(tmp, "hm.tif"), os.path.join(tmp, "out.tif")
        one = os.path.join(tmp, "one.tif")
        with rasterio.open(src, "w", driver="GTiff", width=n, height=n, count=1,
                           dtype="float64", crs="EPSG:32612", blockysize=1,
                           transform=from_origin(4e5, 5e6, 10.0, 10.0)) as ds:
            ds.write(hills_dem(n).astype(np.float64), 1)
        write_dem(one, np.ones((1, 1), dtype=np.float32))
        for rep in range(reps):
            for alt in (45.0, 20.0) if rep % 2 == 0 else (20.0, 45.0):
                w, c, _ = whole_process(demshade_cli(src, dst, 315.0, alt, "--maxsearch", "100"))
                t.setdefault(alt, []).append(w)
                t.setdefault((alt, "cpu"), []).append(c)
            w, c, _ = whole_process(demshade_cli(one, dst, 315.0, 45.0))
            t.setdefault("one", []).append(w)
            t.setdefault(("one", "cpu"), []).append(c)
    lines = [f"issue #15's rayshader case: {n}^2 Gaussian hills, 10 m, float64 one-row strips; "
             f"demshade shade --maxsearch 100, whole process, {reps} repetitions, median "
             f"(range); rayshader ray_shade (maxsearch 100, lambert FALSE) {RAYSHADER_S} s on "
             f"one core as documented in the issue (not rerun: CRAN unreachable); {machine()}",
             "", "| run | wall s | CPU s | rayshader / demshade, wall | CPU |",
             "|---|---|---|---|---|"]
    for alt in (45.0, 20.0):
        w, c = t[alt], t[alt, "cpu"]
        lines.append(f"| sun 315/{alt:g} | {spread(w)} | {spread(c)} | "
                     f"{RAYSHADER_S / statistics.median(w):.1f}x | "
                     f"{RAYSHADER_S / statistics.median(c):.1f}x |")
    w, c = t["one"], t["one", "cpu"]
    lines.append(f"| a 1-cell DEM (the fixed cost of any run) | {spread(w)} | {spread(c)} | "
                 f"{RAYSHADER_S / statistics.median(w):.1f}x (the ceiling) | "
                 f"{RAYSHADER_S / statistics.median(c):.1f}x |")
    return "\n".join(lines), f"speed_rayshader_{n}"


def against(n, mosaic, reps, old, smooth=False):
    """Rows: ``demshade shade`` of another checkout (``old``, run with PYTHONPATH) and of this
    one, alternating with insolation in one run, whole process, on the mosaic as 256^2 DEFLATE
    tiles (or smooth hills in one-row strips), 135/20 and 315/30; medians of ``reps``."""
    old = os.path.abspath(old)
    here = str(HERE.parent)
    t = {}
    with tempfile.TemporaryDirectory() as tmp:
        src, dst = os.path.join(tmp, "dem.tif"), os.path.join(tmp, "out.tif")
        if smooth:
            write_dem(src, hills_dem(n), res=10.0, layout="striped")
        else:
            write_dem(src, mosaic_dem(mosaic, n), layout="tiled")
        for rep in range(reps):
            for az, alt in ((135.0, 20.0), (315.0, 30.0)):
                order = ["old", "new", "insolation"]
                for who in order if rep % 2 == 0 else order[::-1]:
                    if who == "insolation":
                        w, c, _ = whole_process(insolation_file(src, dst, az, alt))
                    else:
                        env = dict(os.environ, PYTHONPATH=old if who == "old" else here)
                        w, c, _ = whole_process(demshade_cli(src, dst, az, alt), env, tmp)
                    t.setdefault((who, az), []).append(w)
                    t.setdefault((who, az, "cpu"), []).append(c)
    scene = (f"smooth hills {n}^2 (10 m), one-row strips" if smooth
             else f"mosaic {mosaic} mirrored to {n}^2, 256^2 DEFLATE tiles")
    lines = [f"{scene}; demshade shade of {old} (old) and of this checkout (new), whole process, "
             f"alternating with insolation, {reps} repetitions, median (range); {machine()}", "",
             "| sun | old wall s | new wall s | insolation wall s | old / insolation | "
             "new / insolation | old CPU s | new CPU s | insolation CPU s |",
             "|---|---|---|---|---|---|---|---|---|"]
    for az, alt in ((135.0, 20.0), (315.0, 30.0)):
        o, nw, i = t["old", az], t["new", az], t["insolation", az]
        lines.append(f"| {az:g}/{alt:g} | {spread(o)} | {spread(nw)} | {spread(i)} | "
                     f"{ratios(o, i)} | {ratios(nw, i)} | {spread(t['old', az, 'cpu'])} | "
                     f"{spread(t['new', az, 'cpu'])} | {spread(t['insolation', az, 'cpu'])} |")
    return "\n".join(lines), f"speed_against_{n}_{'hills' if smooth else mosaic.split('.')[0]}"


def run(job):
    out = subprocess.run([sys.executable, "-c", CHILD, json.dumps(job)], capture_output=True,
                         text=True)
    if out.returncode != 0:
        return None, out.stderr.strip().splitlines()[-1] if out.stderr else "failed"
    res = json.loads(out.stdout.strip().splitlines()[-1])
    for line in out.stderr.splitlines():
        if line.startswith('{"shadowed"'):
            res.update(json.loads(line))
    return res, None


#: five lights at five azimuths, as the background article's DC frames blend
FIVE = [(315, 30), (255, 20), (15, 25), (135, 35), (200, 40)]


def _take(argv, flag, default, kind=float):
    """``(value, argv without the flag)``."""
    if flag not in argv:
        return default, argv
    k = argv.index(flag)
    return kind(argv[k + 1]), argv[:k] + argv[k + 2:]


def main(argv):
    az, argv = _take(argv, "--azimuth", 315.0)
    alt, argv = _take(argv, "--altitude", 30.0)
    relief, argv = _take(argv, "--relief", 1500.0)
    beta, argv = _take(argv, "--beta", 2.2)  # spectral slope: lower = rougher
    mosaic, argv = _take(argv, "--mosaic", None, str)
    nl, argv = _take(argv, "--lights", 1, int)
    reps, argv = _take(argv, "--reps", 3, int)
    only, argv = _take(argv, "--only", None, str)  # "file": the file rows only (exponent runs)
    old, argv = _take(argv, "--against", None, str)
    if "--layouts" in argv or "--api" in argv or "--rayshader" in argv or old:
        n = next((int(a) for a in argv if a.isdigit()), 4000)
        if old:
            text, tag = against(n, mosaic or "exploradores_aster_dem.tif", reps, old,
                                smooth="--smooth" in argv)
        else:
            text, tag = (layouts(n, mosaic or "exploradores_aster_dem.tif", reps)
                         if "--layouts" in argv else api_vs_cli(n, reps) if "--api" in argv
                         else rayshader_case(reps))
        print(text)
        (HERE / "results").mkdir(exist_ok=True)
        (HERE / "results" / f"{tag}.md").write_text(text + "\n")
        return
    sizes = [int(a) for a in argv if a.isdigit()] or [1000, 2000, 4000]
    with_reference = "--reference" in argv
    lights = [list(x) for x in (FIVE * 4)[:nl]] if nl > 1 else None
    rows = []
    ins_shadowed = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in sizes:
            src = os.path.join(tmp, f"dem{n}.tif")
            write_dem(src, mosaic_dem(mosaic, n) if mosaic
                      else fractal_dem(n, relief=relief, beta=beta))
            ins, err = run({"kind": "insolation", "src": src, "azimuth": az, "altitude": alt})
            # as planned: sweep, or exact where cheaper
            for quality in ("default",) if only == "file" else ("draft", "default"):
                res, err2 = run({"kind": "demshade", "quality": quality, "src": src,
                                 "dst": os.path.join(tmp, "out.tif"), "lights": lights,
                                 "azimuth": az, "altitude": alt})
                label = f"demshade {quality} (soft, 10 rays" + (f", {nl} lights)" if lights
                                                                else ")")
                rows.append((n, label, res, ins))
            if only != "file":
                res, _ = run({"kind": "memory", "quality": "default", "src": src,
                              "lights": lights, "azimuth": az, "altitude": alt})
                rows.append((n, "demshade default, array in memory (as insolation is timed"
                             + (f", {nl} lights)" if lights else ")"), res, ins))
            rows.append((n, "insolation shadows (hard)", ins, ins))
            if ins and "shadowed" in ins:
                ins_shadowed.append((n, ins["shadowed"]))
            if with_reference and n == 2000:
                ref, _ = run({"kind": "reference", "src": src, "strip": 20})
                rows.append((n, "reference per-ray march, maxsearch 100 (extrapolated)", ref, ins))
            os.unlink(src)
            print(f"{n} done", file=sys.stderr, flush=True)
    lines = ["| cells | method | seconds | CPU s | ns per cell | ns per cell per light | "
             "peak RSS MB | time / insolation |", "|---|---|---|---|---|---|---|---|"]
    for n, label, res, ins in rows:
        if res is None:
            lines.append(f"| {n}^2 | {label} | failed | | | | | |")
            continue
        ratio = f"{res['seconds'] / ins['seconds']:.2f}" if ins else "n/a"
        per = nl if "lights" in label else 1
        cpu = f"{res['cpu']:.2f}" if res.get("cpu") is not None else ""
        lines.append(f"| {n}^2 | {label} | {res['seconds']:.2f} | {cpu} | "
                     f"{res['seconds'] / n / n * 1e9:.0f} | {res['seconds'] / n / n / per * 1e9:.0f} "
                     f"| {res['rss_mb']:.0f} | {ratio} |")
    for label in {r[1] for r in rows}:
        pts = [(r[0] ** 2, r[2]["seconds"]) for r in rows if r[1] == label and r[2]]
        if len(pts) >= 2:
            x, y = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
            lines.append(f"\ncost exponent of {label}: time ~ cells^{np.polyfit(x, y, 1)[0]:.2f}")
        cpus = [(r[0] ** 2, r[2]["cpu"]) for r in rows
                if r[1] == label and r[2] and r[2].get("cpu")]
        if len(cpus) >= 2:
            x, y = np.log([p[0] for p in cpus]), np.log([p[1] for p in cpus])
            lines.append(f"cost exponent of {label}, CPU time: ~ cells^"
                         f"{np.polyfit(x, y, 1)[0]:.2f}")
    text = machine() + "\n\n" + "\n".join(lines)
    if ins_shadowed:
        text += ("\n\nshare of cells in hard shadow (insolation): "
                 + ", ".join(f"{n}^2 {v:.1%}" for n, v in ins_shadowed))
    print(text)
    (HERE / "results").mkdir(exist_ok=True)
    tag = ("_".join(map(str, sizes)) + (f"_lights{nl}" if nl > 1 else "")
           + (f"_az{az:g}" if az != 315.0 else "") + (f"_alt{alt:g}" if alt != 30.0 else "")
           + (f"_relief{relief:g}" if relief != 1500.0 else "")
           + (f"_beta{beta:g}" if beta != 2.2 else "")
           + (f"_{mosaic.split('.')[0]}" if mosaic else "") + (f"_{only}" if only else ""))
    (HERE / "results" / f"speed_{tag}.md").write_text(text + "\n")


if __name__ == "__main__":
    main(sys.argv[1:])
