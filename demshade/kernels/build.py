"""Compile the entry kernels ahead of time: ``python -m demshade.kernels.build``.

Builds ``demshade/kernels/_aot_<kernel>*.so`` (C extensions, with Numba's ``numba.pycc``)
and their manifest ``_aot.json`` from the Numba kernels of this package, one specialisation per
argument-type signature listed in ``signatures.json``; :mod:`demshade.kernels.dispatch`
then runs them without loading Numba. Needs Numba and a C compiler (``cc``) here; the
module it writes needs neither. ``make install`` runs it; where it cannot (no compiler),
demshade runs the same kernels through Numba's JIT, as before.

``signatures.json`` lists the argument types that the test suite calls each entry kernel
with (``pytest --record-signatures`` rewrites it; the suite fails on a call that the
built module lacks).

The kernels are compiled exactly as the JIT compiles them (no fast-math, the same
source), releasing the GIL as ``nogil=True`` does, for this machine's CPU (the manifest's
fingerprints hold its instruction sets: a module built for another machine is not loaded
there). Needs setuptools (numba.pycc imports it).
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import json
import multiprocessing
import os
import shutil
import sys
import sysconfig
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from . import dispatch

SIGNATURES = dispatch.HERE / "signatures.json"


def numba_type(key):
    """The Numba type of a :func:`dispatch.typekey` key."""
    from numba.core import types

    if key == "none":
        return types.none
    if isinstance(key, str):
        return types.boolean if key == "bool" else getattr(types, key)
    if key[0] == "array":
        _, dtype, ndim, layout, readonly = key
        return types.Array(numba_type(dtype), ndim, layout, readonly=readonly)
    if key[0] == "tuple":
        return types.BaseTuple.from_types([numba_type(k) for k in key[1:]])
    raise ValueError(f"not a kernel argument type: {key!r}")


@contextlib.contextmanager
def _releasing_the_gil():
    """``numba.pycc`` compiles its exports holding the GIL; the JIT kernels are
    ``nogil=True`` (the tile pool runs them on threads), so compile these the same way."""
    from numba.core.compiler import Flags
    from numba.pycc import compiler

    class NoGil(Flags):
        def __init__(self, *a, **k):
            super().__init__(*a, **k)
            self.release_gil = True

    compiler.Flags = NoGil
    try:
        yield
    finally:
        compiler.Flags = Flags


def _compiler() -> str | None:
    """The C compiler numba.pycc will call: ``$CC`` where set, else Python's own."""
    cc = (os.environ.get("CC") or sysconfig.get_config_var("CC") or "cc").split()[0]
    return shutil.which(cc)


def cannot_build() -> str | None:
    """Why this machine cannot build the AOT modules (no C compiler, no Python headers, no
    setuptools for numba.pycc), or None."""
    import importlib.util

    if _compiler() is None:
        return ("no C compiler found (cc, or $CC): install one (Debian: apt-get install gcc)")
    if not (Path(sysconfig.get_paths()["include"]) / "Python.h").is_file():
        return "no Python headers (Python.h) found: install them (Debian: apt-get install python3-dev)"
    if importlib.util.find_spec("setuptools") is None:
        return "numba.pycc needs setuptools: pip install setuptools"
    return None


def symbol_of(name: str, key) -> str:
    """The exported name of kernel ``name``'s specialisation for argument types ``key``
    (from the key itself: a manifest never names another signature's function)."""
    digest = hashlib.sha1(json.dumps(key).encode()).hexdigest()[:12]
    return f"{name}__{digest}"


def _build_one(qualname: str, keys: list, tmp: str) -> dict:
    """Compile one entry kernel's specialisations into its own extension module in ``tmp``
    (run in a worker process); returns its manifest entry. The module's name holds a hash
    of its sources and signatures, so a rebuild never reuses the path of a module that a
    running process may still import."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # numba.pycc's pending deprecation
        from numba.pycc import CC
    kernel = dispatch.ENTRY[qualname]
    jit = kernel.jit
    fingerprint = dispatch.fingerprint(kernel.module)
    build_id = hashlib.sha1((fingerprint + json.dumps(keys)).encode()).hexdigest()[:10]
    cc = CC(f"{dispatch.AOT_NAME}_{kernel.name}_{build_id}")
    cc.target_cpu = "host"  # the manifest's fingerprint holds this CPU's flags
    cc.verbose = False
    cc.output_dir = tmp
    exports = []
    for key in keys:
        args = tuple(numba_type(dispatch._freeze(k)) for k in key)
        jit.compile(args)  # for its return type (and a check that it types)
        symbol = symbol_of(kernel.name, key)
        cc.export(symbol, jit.overloads[args].signature)(jit.py_func)
        exports.append([key, symbol])
    with _releasing_the_gil():
        cc.compile()
    digest = hashlib.sha256((Path(tmp) / cc.output_file).read_bytes()).hexdigest()
    return {"module": cc.output_file, "sha256": digest, "exports": exports,
            "fingerprint": fingerprint}


def build(signatures: Path = SIGNATURES, out_dir: Path = dispatch.HERE,
          only: set | None = None, log=print, jobs: int | None = None) -> Path:
    """Compile the entry kernels' specialisations listed in ``signatures`` into
    ``out_dir`` (``_aot_<kernel>*.so`` and ``_aot.json``), ``jobs`` kernels at a time
    (default: one per CPU, at most 4); returns the manifest's path. ``only``: a set of
    ``module.kernel`` names to build (the rest are left to the JIT)."""
    import numba

    why = cannot_build()
    if why:
        raise RuntimeError(why)
    table = json.loads(Path(signatures).read_text())
    todo = [(q, keys) for q, keys in sorted(table.items()) if only is None or q in only]
    out_dir = Path(out_dir)
    manifest = out_dir / dispatch.MANIFEST.name
    t0 = time.perf_counter()
    jobs = max(1, min(len(todo), jobs or min(os.cpu_count() or 1, 4)))
    with tempfile.TemporaryDirectory(dir=out_dir, prefix=".aot-") as tmp:
        # one extension module per kernel: numba.pycc mistypes an inlined helper of one
        # export compiled after another in the same module (sweep_lit_levels after any)
        if jobs > 1:
            context = multiprocessing.get_context("spawn")
            with ProcessPoolExecutor(jobs, mp_context=context) as pool:
                built = list(pool.map(_build_one, *zip(*[(q, k, tmp) for q, k in todo])))
        else:
            built = [_build_one(q, k, tmp) for q, k in todo]
        entries = {q: entry for (q, _), entry in zip(todo, built)}
        manifest.unlink(missing_ok=True)  # no process may pair new modules with an old manifest
        for kernel in dispatch.ENTRY.values():  # this build's modules, and nothing else
            for old in out_dir.glob(f"{dispatch.AOT_NAME}_{kernel.name}_*"):
                old.unlink()
        for entry in entries.values():
            os.replace(Path(tmp) / entry["module"], out_dir / entry["module"])
        part = Path(tmp) / manifest.name
        part.write_text(json.dumps({"numba": numba.__version__, "cpu": "host", "kernels": entries},
                                   indent=1) + "\n")
        os.replace(part, manifest)
    n = sum(len(e["exports"]) for e in entries.values())
    log(f"demshade: compiled {n} kernel specialisations ahead of time into {out_dir} "
        f"({len(entries)} modules, {time.perf_counter() - t0:.0f} s)")
    return manifest


def read_logs(folder: Path) -> tuple[dict, list]:
    """The kernel logs of :mod:`dispatch` (``DEMSHADE_KERNEL_LOG``) in ``folder``, merged:
    ``({"module.kernel": [argument types, ...]}, misses)``."""
    calls: dict = {}
    misses: set = set()
    for f in sorted(Path(folder).glob("*.json")):
        entry = json.loads(f.read_text())
        for q, keys in entry["calls"].items():
            calls.setdefault(q, set()).update(json.dumps(k) for k in keys)
        misses.update(json.dumps(m) for m in entry["misses"])
    table = {q: [json.loads(k) for k in sorted(keys)] for q, keys in sorted(calls.items())}
    return table, [json.loads(m) for m in sorted(misses)]


def write_signatures(table: dict, path: Path = SIGNATURES, merge: bool = True) -> None:
    """``signatures.json``: the argument types each entry kernel is built for; ``merge``
    adds ``table``'s to those already there (a partial test run removes none)."""
    if merge and Path(path).is_file():
        old = json.loads(Path(path).read_text())
        table = {q: sorted({json.dumps(k) for k in old.get(q, []) + table.get(q, [])})
                 for q in sorted(set(old) | set(table))}
        table = {q: [json.loads(k) for k in keys] for q, keys in table.items()}
    lines = []
    for q, keys in table.items():
        rows = ",\n".join(f"  {json.dumps(k)}" for k in keys)
        lines.append(f" {json.dumps(q)}: [\n{rows}\n ]")
    Path(path).write_text("{\n" + ",\n".join(lines) + "\n}\n")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m demshade.kernels.build", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--signatures", type=Path, default=SIGNATURES)
    p.add_argument("-o", "--out-dir", type=Path, default=dispatch.HERE)
    p.add_argument("-j", "--jobs", type=int, default=None, help="kernels compiled at a time")
    args = p.parse_args(argv)
    try:
        build(args.signatures, args.out_dir, jobs=args.jobs)
    except Exception as e:  # noqa: BLE001  (a build tool: one line, and the JIT stays)
        print(f"demshade: kernels not compiled ahead of time ({e}); Numba's JIT runs them",
              file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
