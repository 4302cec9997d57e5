"""Start-up and first-run cost of the demshade command (#15, #13).

Rows: ``python -c pass`` (the interpreter alone), ``demshade --version``, ``--help``,
``shade --help``, a warm ``demshade shade`` of a 1-cell raster (the fixed cost of every
run), and ``demshade shade`` of sample DEMs on Numba's JIT kernels (``DEMSHADE_KERNELS=jit``)
warm (Numba's cache filled) and cold (an empty ``NUMBA_CACHE_DIR``: every kernel the run
uses is compiled), and on the default kernels (the ahead-of-time compiled ones where built:
nothing to compile) with an empty cache. Every run is a whole process;
the rows are timed in turns (one run of each, then again), so a busy machine slows them
alike. Wall time and CPU time (user + system of the child, steadier than wall on a shared
machine) are medians.

    python bench/startup.py                       # 10 repeats (3 for the cold rows)
    python bench/startup.py --repeat 20 --cold 5 --out bench/results/startup.md
    python bench/startup.py --code /work/base     # another checkout's code (PYTHONPATH)
"""

import argparse
import json
import os
import pathlib
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))
from speed import INSOLATION_FILE, has_insolation  # noqa: E402

SAMPLE = ROOT / "sample_data"
#: sample DEMs for the warm/cold rows: (file, extra shade options, what it is)
DEMS = [("rmnp_dem.tif", ["--altitude", "20"], "187 x 152, geographic"),
        ("jacksboro_srtm3.tif", ["--altitude", "20"], "344 x 403, geographic")]


def run(cmd, env, cwd) -> tuple:
    """(wall s, cpu s) of one run of ``cmd``; fails loudly on a non-zero exit. It runs in
    the scratch folder: from a checkout, ``python -m`` would import that checkout first."""
    start = time.perf_counter()
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            cwd=cwd)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - start
    err = proc.stderr.read().decode(errors="replace")
    proc.stderr.close()
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        sys.exit(f"{' '.join(map(str, cmd))} exited {proc.returncode}: {err.strip()}")
    return wall, usage.ru_utime + usage.ru_stime


def one_cell(path):
    import numpy as np
    import rasterio
    from rasterio.transform import from_origin

    with rasterio.open(path, "w", driver="GTiff", width=1, height=1, count=1, dtype="float32",
                       crs="EPSG:32613", transform=from_origin(440000, 4450000, 30, 30)) as d:
        d.write(np.array([[100.0]], dtype="float32"), 1)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=10, help="runs of each start-up row")
    ap.add_argument("--cold", type=int, default=3, help="runs of each warm/cold DEM row")
    ap.add_argument("--code", help="run this checkout's demshade (PYTHONPATH), with python -m")
    ap.add_argument("--out", help="also write the table (markdown) here")
    args = ap.parse_args(argv)

    env = dict(os.environ)
    script = pathlib.Path(sys.executable).with_name("demshade")
    if args.code:
        env["PYTHONPATH"] = os.path.abspath(args.code)
        ds = [sys.executable, "-m", "demshade"]
        how = f"python -m demshade, PYTHONPATH={args.code}"
    elif script.exists():
        ds = [str(script)]
        how = "the demshade console script"
    else:
        ds = [sys.executable, "-m", "demshade"]
        how = "python -m demshade"

    work = pathlib.Path(tempfile.mkdtemp(prefix="demshade-startup-"))
    try:
        cell = work / "one.tif"
        one_cell(cell)
        warm_cache = work / "warm-cache"
        out = work / "out.tif"
        quick = {
            "python -c pass": [sys.executable, "-c", "pass"],
            "demshade --version": [*ds, "--version"],
            "demshade --help": [*ds, "--help"],
            "demshade shade --help": [*ds, "shade", "--help"],
            "demshade shade (1 cell, warm)": [*ds, "shade", str(cell), "-o", str(out), "-q",
                                              "--overwrite"],
        }
        # the same 1-cell run on Numba's JIT kernels (warm cache), where the ahead-of-time
        # kernels are what the row above runs
        quick["demshade shade (1 cell, JIT kernels, warm)"] = quick["demshade shade (1 cell, warm)"]
        JIT = {"DEMSHADE_KERNELS": "jit"}
        dems = {name: [*ds, "shade", str(SAMPLE / name), "-o", str(out), "-q", "--overwrite",
                       *opts] for name, opts, _ in DEMS}
        # insolation (hard shadows, Numba too) on the same DEMs and sun (315/20), whole
        # process, where it is installed: its own warm and cold start beside demshade's
        peer = {name: [sys.executable, "-c", INSOLATION_FILE, json.dumps(
            {"src": str(SAMPLE / name), "dst": str(work / "ins.tif"), "azimuth": 315.0,
             "altitude": 20.0})] for name, _, _ in DEMS} if has_insolation() else {}
        warm_env = {**env, "NUMBA_CACHE_DIR": str(warm_cache)}
        kernels = subprocess.run([sys.executable, "-c", "from demshade.kernels import dispatch; "
                                  "print(dispatch.status())"], env=env, cwd=work,
                                 capture_output=True, text=True, check=True).stdout.strip()
        for cmd in (quick["demshade shade (1 cell, warm)"], *dems.values(), *peer.values()):
            run(cmd, {**warm_env, **JIT}, work)  # fills the warm cache (and the OS's file cache)
            run(cmd, warm_env, work)
        times = {}
        for _ in range(args.repeat):
            for label, cmd in quick.items():
                extra = JIT if "JIT" in label else {}
                times.setdefault(label, []).append(run(cmd, {**warm_env, **extra}, work))
        for _ in range(args.cold):
            for name, cmd in dems.items():
                cold = work / "cold-cache"
                shutil.rmtree(cold, ignore_errors=True)
                times.setdefault((name, "cold"), []).append(
                    run(cmd, {**env, **JIT, "NUMBA_CACHE_DIR": str(cold)}, work))
                times.setdefault((name, "warm"), []).append(run(cmd, {**warm_env, **JIT}, work))
                shutil.rmtree(cold, ignore_errors=True)
                times.setdefault((name, "aot"), []).append(
                    run(cmd, {**env, "NUMBA_CACHE_DIR": str(cold)}, work))
                if name in peer:
                    shutil.rmtree(cold, ignore_errors=True)
                    times.setdefault((name, "peer cold"), []).append(
                        run(peer[name], {**env, "NUMBA_CACHE_DIR": str(cold)}, work))
                    times.setdefault((name, "peer warm"), []).append(
                        run(peer[name], warm_env, work))
    finally:
        shutil.rmtree(work, ignore_errors=True)

    def med(label, k):
        return statistics.median(t[k] for t in times[label])

    lines = [f"Whole process, {how}; medians of {args.repeat} runs (start-up rows) and "
             f"{args.cold} (DEM rows), timed in turns; CPU = user + system of the child.",
             f"Load average when it ended: {', '.join(f'{x:.1f}' for x in os.getloadavg())} "
             f"on {os.cpu_count()} cores. Default {kernels}; the JIT rows set "
             f"DEMSHADE_KERNELS=jit.", "",
             "| run | wall s | CPU s |", "|---|---|---|"]
    for label in quick:
        lines.append(f"| {label} | {med(label, 0):.3f} | {med(label, 1):.3f} |")
    lines += ["", "| sample DEM (`shade`, file to file) | JIT warm wall s | JIT cold wall s | "
              "cold / warm (wall) | JIT warm CPU s | JIT cold CPU s | cold / warm (CPU) | "
              "default kernels, empty Numba cache: wall s | CPU s | / JIT warm (CPU) |",
              "|---|---|---|---|---|---|---|---|---|---|"]
    for name, opts, what in DEMS:
        w, c, a = (name, "warm"), (name, "cold"), (name, "aot")
        lines.append(f"| {name} ({what}) {' '.join(opts)} | {med(w, 0):.2f} | {med(c, 0):.2f} | "
                     f"{med(c, 0) / med(w, 0):.2f}x | {med(w, 1):.2f} | {med(c, 1):.2f} | "
                     f"{med(c, 1) / med(w, 1):.2f}x | {med(a, 0):.2f} | {med(a, 1):.2f} | "
                     f"{med(a, 1) / med(w, 1):.2f}x |")
    if peer:
        lines += ["", "The same DEMs, sun 315/20, against insolation (hard shadows, Numba too; "
                  "whole process, reading the GeoTIFF and writing its shadows), in the same "
                  "turns:", "",
                  "| sample DEM | insolation warm CPU s | insolation cold CPU s | "
                  "insolation cold / warm | demshade (JIT) / insolation, warm | cold | "
                  "demshade (default kernels) / insolation, warm |",
                  "|---|---|---|---|---|---|---|"]
        for name, _, _ in DEMS:
            w, c = (name, "peer warm"), (name, "peer cold")
            lines.append(f"| {name} | {med(w, 1):.2f} | {med(c, 1):.2f} | "
                         f"{med(c, 1) / med(w, 1):.2f}x | "
                         f"{med((name, 'warm'), 1) / med(w, 1):.2f}x | "
                         f"{med((name, 'cold'), 1) / med(c, 1):.2f}x | "
                         f"{med((name, 'aot'), 1) / med(w, 1):.2f}x |")
    text = "\n".join(lines)
    print(text)
    if args.out:
        pathlib.Path(args.out).write_text(text + "\n")


if __name__ == "__main__":
    main()
