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
"""

import json
import os
import pathlib
import subprocess
import sys
import tempfile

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


def write_dem(path, z, res=30.0):
    import rasterio
    from rasterio.transform import from_origin
    with rasterio.open(path, "w", driver="GTiff", width=z.shape[1], height=z.shape[0], count=1,
                       dtype="float32", crs="EPSG:32612", transform=from_origin(4e5, 5e6, res, res),
                       tiled=True, blockxsize=256, blockysize=256, compress="DEFLATE") as ds:
        ds.write(z, 1)


CHILD = r'''
import json, sys, time, math
import numpy as np
job = json.loads(sys.argv[1])
WARM = ({"lights": job["lights"]} if job.get("lights")
        else {"azimuth": job.get("azimuth", 315), "altitude": job.get("altitude", 30)})
if job["kind"] == "demshade":
    import rasterio, demshade
    with rasterio.open(job["src"]) as ds:  # warm the JIT cache on a corner of this scene
        demshade.shade(ds.read(1, window=((0, 256), (0, 256))).astype(float), cellsize=(30, 30),
                       quality=job["quality"], **WARM)
    t = time.perf_counter()
    kw = ({"lights": job["lights"]} if job.get("lights")
          else {"azimuth": job.get("azimuth", 315), "altitude": job.get("altitude", 30)})
    demshade.shade_file(job["src"], job["dst"], overwrite=True, quality=job["quality"],
                        rays=10, **kw)
    dt = time.perf_counter() - t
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
    t = time.perf_counter()
    lit = shadows(z, 30.0, sv)
    dt = time.perf_counter() - t
    print(json.dumps({"shadowed": float(1.0 - lit.mean())}), file=sys.stderr)
# VmHWM, not ru_maxrss: on Linux ru_maxrss survives exec and would report the forking
# parent's high-water mark
hwm = [l for l in open("/proc/self/status") if l.startswith("VmHWM")][0].split()[1]
print(json.dumps({"seconds": dt, "rss_mb": int(hwm) / 1024}))
'''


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
            for quality in ("draft", "default"):  # as planned: sweep, or exact where cheaper
                res, err2 = run({"kind": "demshade", "quality": quality, "src": src,
                                 "dst": os.path.join(tmp, "out.tif"), "lights": lights,
                                 "azimuth": az, "altitude": alt})
                label = f"demshade {quality} (soft, 10 rays" + (f", {nl} lights)" if lights
                                                                else ")")
                rows.append((n, label, res, ins))
            res, _ = run({"kind": "memory", "quality": "default", "src": src, "lights": lights,
                          "azimuth": az, "altitude": alt})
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
    lines = ["| cells | method | seconds | ns per cell | ns per cell per light | peak RSS MB | "
             "time / insolation |", "|---|---|---|---|---|---|---|"]
    for n, label, res, ins in rows:
        if res is None:
            lines.append(f"| {n}^2 | {label} | failed | | | | |")
            continue
        ratio = f"{res['seconds'] / ins['seconds']:.2f}" if ins else "n/a"
        per = nl if "lights" in label else 1
        lines.append(f"| {n}^2 | {label} | {res['seconds']:.2f} | "
                     f"{res['seconds'] / n / n * 1e9:.0f} | {res['seconds'] / n / n / per * 1e9:.0f} "
                     f"| {res['rss_mb']:.0f} | {ratio} |")
    for label in {r[1] for r in rows}:
        pts = [(r[0] ** 2, r[2]["seconds"]) for r in rows if r[1] == label and r[2]]
        if len(pts) >= 2:
            x, y = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
            lines.append(f"\ncost exponent of {label}: time ~ cells^{np.polyfit(x, y, 1)[0]:.2f}")
    text = "\n".join(lines)
    if ins_shadowed:
        text += ("\n\nshare of cells in hard shadow (insolation): "
                 + ", ".join(f"{n}^2 {v:.1%}" for n, v in ins_shadowed))
    print(text)
    (HERE / "results").mkdir(exist_ok=True)
    tag = ("_".join(map(str, sizes)) + (f"_lights{nl}" if nl > 1 else "")
           + (f"_az{az:g}" if az != 315.0 else "") + (f"_alt{alt:g}" if alt != 30.0 else "")
           + (f"_relief{relief:g}" if relief != 1500.0 else "")
           + (f"_beta{beta:g}" if beta != 2.2 else "")
           + (f"_{mosaic.split('.')[0]}" if mosaic else ""))
    (HERE / "results" / f"speed_{tag}.md").write_text(text + "\n")


if __name__ == "__main__":
    main(sys.argv[1:])
