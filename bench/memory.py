"""Peak memory and time vs raster size, on VRTs over generated GeoTIFF tiles.

For each size N (default 2000 5000 10000 20000), writes an N x N DEM as
2000 x 2000 GeoTIFF tiles of smooth synthetic terrain (continuous across
tiles: a sum of separable waves, 30 m cells, about 1500 m of relief) and a
VRT over them, then runs ``demshade shade VRT -o OUT`` with default settings
in a fresh process and reads its peak resident memory (VmHWM). Prints a
markdown table with demshade's own estimate (``demshade plan``) beside it.

    python bench/memory.py                      # 2000 5000 10000 20000
    python bench/memory.py 2000 4000 --memory-limit 600
    python bench/memory.py --keep /big/disk     # where tiles and outputs go
"""

import argparse
import json
import os
import pathlib
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np

TILE = 2000
RES = 30.0
HERE = pathlib.Path(__file__).resolve().parent


def terrain(rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """Smooth terrain (metres) at the given row and column indices of the big raster."""
    rng = np.random.default_rng(42)
    y = rows[:, None] * RES
    x = cols[None, :] * RES
    z = np.zeros((rows.size, cols.size), dtype=np.float32)
    for k in range(12):
        wl = 40000.0 / (1.6 ** k)
        a = 700.0 / (1.5 ** k)
        fx = np.sin(2 * np.pi * x / wl * rng.uniform(0.5, 1.5) + rng.uniform(0, 6.3))
        fy = np.cos(2 * np.pi * y / wl * rng.uniform(0.5, 1.5) + rng.uniform(0, 6.3))
        z += (a * fy * fx).astype(np.float32)
    return z + 1600.0


def make_vrt(n: int, folder: pathlib.Path) -> pathlib.Path:
    import rasterio
    from rasterio.transform import from_origin

    folder.mkdir(parents=True, exist_ok=True)
    sources = []
    for r0 in range(0, n, TILE):
        for c0 in range(0, n, TILE):
            h, w = min(TILE, n - r0), min(TILE, n - c0)
            path = folder / f"t_{r0}_{c0}.tif"
            if not path.exists():
                z = terrain(np.arange(r0, r0 + h), np.arange(c0, c0 + w))
                with rasterio.open(path, "w", driver="GTiff", width=w, height=h, count=1,
                                   dtype="float32", crs="EPSG:32612",
                                   transform=from_origin(4e5 + c0 * RES, 5e6 - r0 * RES, RES, RES),
                                   tiled=True, blockxsize=256, blockysize=256,
                                   compress="LZW") as ds:
                    ds.write(z, 1)
            sources.append((path, r0, c0, h, w))
    vrt = folder / f"dem_{n}.vrt"
    parts = [f'<VRTDataset rasterXSize="{n}" rasterYSize="{n}">',
             '<SRS dataAxisToSRSAxisMapping="1,2">EPSG:32612</SRS>',
             f"<GeoTransform>4e5, {RES}, 0, 5e6, 0, {-RES}</GeoTransform>",
             '<VRTRasterBand dataType="Float32" band="1">']
    for path, r0, c0, h, w in sources:
        parts.append(f'<SimpleSource><SourceFilename relativeToVRT="1">{path.name}</SourceFilename>'
                     f'<SourceBand>1</SourceBand>'
                     f'<SrcRect xOff="0" yOff="0" xSize="{w}" ySize="{h}"/>'
                     f'<DstRect xOff="{c0}" yOff="{r0}" xSize="{w}" ySize="{h}"/></SimpleSource>')
    parts += ["</VRTRasterBand>", "</VRTDataset>"]
    vrt.write_text("\n".join(parts))
    return vrt


CHILD = r"""
import json, sys, time
import demshade
src, dst, limit = sys.argv[1], sys.argv[2], sys.argv[3]
kw = {} if limit == "none" else {"memory_limit": float(limit)}
t = time.perf_counter()
r = demshade.shade_file(src, dst, overwrite=True, altitude=30, **kw)
dt = time.perf_counter() - t
hwm = [l for l in open("/proc/self/status") if l.startswith("VmHWM")][0].split()[1]
print(json.dumps({"seconds": dt, "rss_mb": int(hwm) / 1024, "tiles": r.tiles,
                  "tile_size": r.tile_size, "workers": r.workers,
                  "estimate_mb": r.memory_mb}))
"""


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sizes", nargs="*", type=int, default=[2000, 5000, 10000, 20000])
    ap.add_argument("--memory-limit", default="none")
    ap.add_argument("--keep", default=None, help="folder for tiles and outputs (kept)")
    args = ap.parse_args()
    root = pathlib.Path(args.keep or tempfile.mkdtemp(prefix="demshade-mem-"))
    rows = []
    try:
        for n in args.sizes:
            t0 = time.perf_counter()
            vrt = make_vrt(n, root / f"n{n}")
            gen = time.perf_counter() - t0
            out = root / f"shadow_{n}.tif"
            proc = subprocess.run([sys.executable, "-c", CHILD, str(vrt), str(out),
                                   str(args.memory_limit)], capture_output=True, text=True)
            if proc.returncode:
                print(proc.stderr, file=sys.stderr)
                raise SystemExit(proc.returncode)
            res = json.loads(proc.stdout.strip().splitlines()[-1])
            res["n"], res["gen"] = n, gen
            rows.append(res)
            print(f"{n}^2: {res['seconds']:.1f} s, peak {res['rss_mb']:.0f} MB "
                  f"(estimate {res['estimate_mb']:.0f}), {res['tiles']} tiles", file=sys.stderr)
            os.unlink(out)
            if not args.keep:
                shutil.rmtree(root / f"n{n}")
    finally:
        if not args.keep:
            shutil.rmtree(root, ignore_errors=True)
    lines = ["| cells | seconds | ns per cell | peak RSS MB | estimated MB | tiles x size | workers |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['n']}^2 | {r['seconds']:.1f} | {r['seconds'] / r['n'] ** 2 * 1e9:.0f} | "
                     f"{r['rss_mb']:.0f} | {r['estimate_mb']:.0f} | {r['tiles']} x {r['tile_size']} | "
                     f"{r['workers']} |")
    table = "\n".join(lines)
    print(table)
    tag = "_".join(str(n) for n in args.sizes)
    (HERE / "results").mkdir(exist_ok=True)
    (HERE / "results" / f"memory_{tag}.md").write_text(
        f"`demshade shade` defaults (sun 315/30), memory limit {args.memory_limit}; "
        "VRT over 2000^2 LZW GeoTIFF tiles\n\n" + table + "\n")


if __name__ == "__main__":
    main()
