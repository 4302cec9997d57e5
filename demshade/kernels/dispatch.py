"""The entry kernels, as the rest of demshade calls them: ahead-of-time compiled where
built, else Numba's JIT.

An *entry kernel* is a kernel that Python calls (the others are inlined or called from
kernels). Every such call goes through a :class:`Kernel` here, which runs

* the specialisation for the call's argument types in the kernel's ahead-of-time (AOT)
  compiled module ``demshade/kernels/_aot_<kernel>_<hash>*.so``, built by ``python -m
  demshade.kernels.build`` (``make install`` builds them; it needs a C compiler), when
  their manifest (``_aot.json``) says it was built from the present source of its kernel
  module and of the kernel modules that one imports (:func:`sources_of`), for this
  Python, NumPy and CPU, and the module file is the one it names (its SHA-256); or else
* the Numba JIT kernel of the same name (compiled on its first call, then cached on disk
  by ``cache=True``): the same source, and the oracle the AOT module is tested against,
  bit for bit.

Importing this module loads no Numba, and a process whose every kernel call finds its
AOT specialisation never loads it: that saves importing Numba and starting its compiler
(about 0.6 s of CPU) on every run, and a first run compiles nothing. A call with argument
types that the AOT module lacks (a new code path; the suite checks that its own calls all
find one) runs the JIT kernel: slower to start, never wrong. The AOT functions trust
their arguments' types (a mismatch would crash, not raise), so the type of every argument
is matched exactly, as Numba types it (:func:`typekey`), before a call.

``DEMSHADE_KERNELS=jit`` in the environment turns the AOT module off (a check, or a
machine where it misbehaves).
"""

from __future__ import annotations

import atexit
import contextlib
import functools
import hashlib
import importlib
import importlib.util
import json
import os
import platform
import re
import sys
import threading
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
#: The AOT modules' name prefix (C extensions in this package, one per kernel) and their
#: manifest.
AOT_NAME = "_aot"
MANIFEST = HERE / "_aot.json"
#: The sources every AOT module depends on besides its kernel's own module (checked too).
COMMON_SOURCES = ("__init__", "build")

_LOCK = threading.Lock()
_STATE: dict = {}
#: ``{"module.kernel": {argument types}}`` of every call in this process, and the calls of a
#: kernel built ahead of time (and current) that found no specialisation for their argument
#: types: kept where ``DEMSHADE_KERNEL_LOG=DIR`` is set, and written to ``DIR/<pid>.json``
#: at exit (the test suite sets it, fails on any miss, and can add the calls to
#: ``signatures.json``). A stale kernel's calls are no misses: its signatures are there.
CALLS: dict = {}
MISSES: set = set()
_LOG = os.environ.get("DEMSHADE_KERNEL_LOG")


def _write_log():
    if not (CALLS or MISSES):
        return
    entry = {"calls": {q: sorted(keys, key=json.dumps) for q, keys in CALLS.items()},
             "misses": sorted(MISSES, key=json.dumps)}
    with contextlib.suppress(OSError):
        Path(_LOG, f"{os.getpid()}.json").write_text(json.dumps(entry))


if _LOG:
    atexit.register(_write_log)


_IMPORT = re.compile(r"from\s+\.(\w*)\s+import\s+(.*)")


def _relative_imports(source: str) -> list[str]:
    """The names a source imports relatively: ``x`` of ``from .x import ...`` and each
    name of ``from . import a, b as c`` (parenthesised lists over several lines too)."""
    found, lines = [], iter(source.splitlines())
    for line in lines:
        m = _IMPORT.match(line.strip())
        if not m:
            continue
        if m.group(1):
            found.append(m.group(1))
            continue
        names = m.group(2).split("#")[0]
        while "(" in names and ")" not in names:
            names += " " + next(lines, ")").split("#")[0]
        for name in names.strip("() ").replace(")", "").split(","):
            if name.strip():
                found.append(name.split()[0])
    return found


def sources_of(module: str, folder: Path = HERE) -> list[str]:
    """The kernel modules whose source the kernels of ``module`` are compiled from: itself,
    the common ones, and every kernel module it imports (``from .x import ...`` or
    ``from . import x``), transitively."""
    todo, seen = [module, *COMMON_SOURCES], set()
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen.add(name)
        for n in _relative_imports((folder / f"{name}.py").read_text()):
            if n != "dispatch" and (folder / f"{n}.py").is_file():  # (this module: no kernels)
                todo.append(n)
    return sorted(seen)


def fingerprint(module: str, folder: Path = HERE) -> str:
    """What the AOT build of a kernel of ``module`` (``"raymarch"``, ...) must match: the
    sources it is compiled from (:func:`sources_of`), Python, NumPy and the machine (its
    CPU's instruction sets: the modules are compiled for the CPU they are built on).
    Editing one kernel module makes only the kernels compiled from it stale."""
    h = hashlib.sha256()
    for name in sources_of(module, folder):
        h.update(name.encode())
        h.update((folder / f"{name}.py").read_bytes())
    h.update(f"{sys.version}|{np.__version__}|{platform.machine()}|{_cpu()}".encode())
    return h.hexdigest()


@functools.cache
def _cpu() -> str:
    """The CPU's model and instruction-set flags (Linux), else what ``platform`` knows."""
    try:
        with open("/proc/cpuinfo") as f:
            info = f.read(1 << 16).split("\n\n", 1)[0]
    except OSError:
        return platform.processor()
    keep = ("vendor_id", "model name", "flags", "Features", "CPU implementer", "CPU part")
    return "|".join(line for line in info.splitlines() if line.split(":")[0].strip() in keep)


def typekey(v):
    """The argument type of ``v`` as Numba's ``typeof`` gives it, in a plain, hashable form
    (``("array", dtype, ndim, layout, readonly)``, a dtype name, ``("tuple", ...)`` or
    ``"none"``); ``None`` for a value this module does not dispatch (the JIT then runs)."""
    if isinstance(v, np.ndarray):
        if type(v) is not np.ndarray and isinstance(v, np.ma.MaskedArray):
            return None  # Numba refuses masked arrays: so does the JIT path
        f = v.flags
        if not f.aligned or v.dtype.byteorder == ">" or v.dtype.kind not in "fiub":
            return None
        layout = "C" if f.c_contiguous else ("F" if f.f_contiguous else "A")
        return ("array", v.dtype.name, v.ndim, layout, not f.writeable)
    if isinstance(v, bool | np.bool_):
        return "bool"
    if isinstance(v, int):
        return "int64" if -(2**63) <= v < 2**63 else None
    if isinstance(v, float):
        return "float64"
    if isinstance(v, np.generic):
        return v.dtype.name if v.dtype.kind in "fiu" else None
    if isinstance(v, tuple):
        keys = tuple(typekey(x) for x in v)
        return None if not keys or None in keys else ("tuple", *keys)
    if v is None:
        return "none"
    return None


def _freeze(k):
    """A key read back from JSON (lists) as :func:`typekey` makes it (tuples)."""
    return tuple(_freeze(x) for x in k) if isinstance(k, list) else k


def disabled() -> bool:
    """True where ``DEMSHADE_KERNELS=jit`` turns the AOT module off."""
    return os.environ.get("DEMSHADE_KERNELS", "").strip().lower() == "jit"


def aot_tables() -> dict:
    """``{"module.kernel": {argument types: function}}`` from this package's AOT module
    where it is built and current, else ``{}`` (not built; stale: the kernel sources,
    Python, NumPy or machine changed; or turned off). Loaded once per process."""
    with _LOCK:
        if "tables" not in _STATE:
            if disabled():
                _STATE["tables"], _STATE["why"] = {}, "turned off (DEMSHADE_KERNELS=jit)"
            else:
                _STATE["tables"], _STATE["why"] = load_tables(HERE, __package__)
        return _STATE["tables"]


def load_tables(folder: Path, package: str | None = None) -> tuple[dict, str | None]:
    """The AOT modules built into ``folder`` (their manifest ``_aot.json`` and the modules it
    names) as ``(tables, None)``, or ``({}, why not)``. A kernel's module is loaded on its
    first call; ``package``: the package the modules are imported into."""
    try:
        manifest = json.loads((Path(folder) / MANIFEST.name).read_text())
    except (OSError, ValueError):
        return {}, "not built (python -m demshade.kernels.build)"
    try:
        entries = manifest["kernels"]
        prints = {m: fingerprint(m) for m in {q.split(".")[0] for q in entries}}
        current = {q: e for q, e in entries.items() if e["fingerprint"] == prints[q.split(".")[0]]}
        if not current:
            return {}, "stale: the kernels, Python, NumPy or machine changed since they were built"
        tables = {q: _Table(Path(folder) / entry["module"], package,
                            {_freeze(key): symbol for key, symbol in entry["exports"]},
                            entry["sha256"])
                  for q, entry in current.items()}
    except (KeyError, TypeError, ValueError, OSError, AttributeError) as e:
        return {}, f"cannot be read ({e})"
    for t in tables.values():
        if not t.path.is_file():
            return {}, f"cannot be loaded (no {t.path.name})"
    return tables, None


class _Table:
    """One kernel's AOT module: ``get(argument types)`` gives the compiled function, or
    None. The module is imported on the first ``get``."""

    def __init__(self, path: Path, package: str | None, symbols: dict, digest: str | None):
        self.path = path
        self.digest = digest
        self.name = path.name.split(".")[0]
        if package:
            self.name = f"{package}.{self.name}"
        self.symbols = symbols
        self.functions: dict | None = None

    def __len__(self):
        return len(self.symbols)

    def get(self, key):
        functions = self.functions
        if functions is None:
            try:
                functions = self._load()
            except (ImportError, OSError, AttributeError):
                functions = {}  # a broken module: the JIT runs this kernel
            self.functions = functions
        return functions.get(key)

    def _load(self) -> dict:
        with _LOCK:
            module = sys.modules.get(self.name)
            if module is None or Path(getattr(module, "__file__", "")) != self.path:
                data = self.path.read_bytes()
                if self.digest and hashlib.sha256(data).hexdigest() != self.digest:
                    raise ImportError(f"{self.path.name} is not the module the manifest names")
                spec = importlib.util.spec_from_file_location(self.name, self.path)
                module = importlib.util.module_from_spec(spec)
                spec.loader.exec_module(module)
                sys.modules[self.name] = module
        return {key: getattr(module, symbol) for key, symbol in self.symbols.items()}


def reset() -> None:
    """Forget the loaded AOT tables (a test that changes ``DEMSHADE_KERNELS`` or the module)."""
    with _LOCK:
        _STATE.clear()
    for k in ENTRY.values():
        k._table = None


def status() -> str:
    """One line on where the kernels come from in this process (for ``-v`` and tests)."""
    tables = aot_tables()
    if tables:
        n = sum(map(len, tables.values()))
        stale = len(ENTRY) - len(tables)
        return (f"kernels: ahead-of-time compiled ({n} specialisations"
                + (f"; {stale} kernels stale or not built: the JIT runs them)" if stale else ")"))
    return f"kernels: Numba JIT (the ahead-of-time modules are {_STATE['why']})"


class Kernel:
    """A callable entry kernel: ``module.name`` of this package (see the module docstring).

    ``jit`` is the Numba dispatcher itself (importing it loads Numba)."""

    __slots__ = ("module", "name", "_table")

    def __init__(self, module: str, name: str):
        self.module = module
        self.name = name
        self._table = None

    @property
    def qualname(self) -> str:
        return f"{self.module}.{self.name}"

    @property
    def jit(self):
        return getattr(importlib.import_module(f"{__package__}.{self.module}"), self.name)

    def __call__(self, *args):
        table = self._table
        if table is None:
            table = self._table = aot_tables().get(self.qualname, {})
        if table or _LOG:
            key = tuple(map(typekey, args))
            f = table.get(key)
            if _LOG:
                CALLS.setdefault(self.qualname, set()).add(key)
                if f is None and table:
                    MISSES.add((self.qualname, key))
            if f is not None:
                return f(*args)
        return self.jit(*args)

    def __repr__(self):
        return f"Kernel({self.qualname!r})"


max_pyramid = Kernel("raymarch", "max_pyramid")
exact_horizon = Kernel("raymarch", "exact_horizon")
exact_horizon_uniform = Kernel("raymarch", "exact_horizon_uniform")
first_patch_under = Kernel("raymarch", "first_patch_under")
march_horizon = Kernel("raymarch", "march_horizon")
raymarch_shade = Kernel("raymarch", "raymarch_shade")
sweep_horizon = Kernel("sweep", "sweep_horizon")
sweep_lit_levels = Kernel("sweep", "sweep_lit_levels")
sweep_dark = Kernel("sweep", "sweep_dark")
count_lit_rays = Kernel("intensity", "count_lit_rays")
disc_lit_fraction = Kernel("intensity", "disc_lit_fraction")
local_rays = Kernel("local", "local_rays")
hillshade = Kernel("hillshade", "hillshade")
sky_accumulate = Kernel("sky", "sky_accumulate")
count_sun_rays = Kernel("sunhours", "count_sun_rays")
split_angles = Kernel("sunhours", "split_angles")
irradiate_sun_rays = Kernel("sunhours", "irradiate_sun_rays")
block_sun_rays = Kernel("sunhours", "block_sun_rays")
lit_hours = Kernel("sunhours", "lit_hours")
irradiate_sun_rays_into = Kernel("sunhours", "irradiate_sun_rays_into")
surface_normals = Kernel("sunhours", "surface_normals")

#: Every entry kernel, by ``module.name``.
ENTRY = {k.qualname: k for k in (
    max_pyramid, exact_horizon, exact_horizon_uniform, first_patch_under, march_horizon,
    raymarch_shade, sweep_horizon, sweep_lit_levels, sweep_dark, count_lit_rays,
    disc_lit_fraction, local_rays, hillshade, sky_accumulate, count_sun_rays, split_angles,
    irradiate_sun_rays, surface_normals, block_sun_rays, lit_hours, irradiate_sun_rays_into)}
