"""The ahead-of-time compiled kernels (demshade.kernels.dispatch, .build; #15): argument
types matched exactly as Numba types them, a module used only when built from these
sources, and the same bits as the JIT kernels on every command's paths."""

import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

import demshade
from demshade.cli.main import cli
from demshade.kernels import build, dispatch

from conftest import SAMPLE

HAS_CC = build.cannot_build() is None
needs_cc = pytest.mark.skipif(not HAS_CC, reason=f"{build.cannot_build()}: the JIT runs the kernels")

VALUES = [
    np.zeros((3, 4)), np.zeros((3, 4), np.float32), np.zeros(5, np.int64), np.zeros(5, np.bool_),
    np.zeros((4, 3)).T, np.zeros((4, 6))[:, ::2], np.zeros((1, 5)), np.zeros((2, 2, 2), np.uint8),
    np.zeros(3, np.int32), 1.5, 3, True, False, np.float32(2.0), np.float64(2.0), np.int64(7),
    np.int32(7), np.bool_(True), (1, 2, 3), (1.0, 2), (np.zeros(2), 1.0), None,
]


def readonly(a):
    a = a.copy()
    a.flags.writeable = False
    return a


@pytest.mark.parametrize("v", [*VALUES, readonly(np.zeros((2, 3)))], ids=repr)
def test_typekey_is_numbas_typeof(v):
    import numba

    key = dispatch.typekey(v)
    assert key is not None
    assert build.numba_type(key) == numba.typeof(v)
    # and it survives the manifest's JSON
    assert dispatch._freeze(json.loads(json.dumps(key))) == key


@pytest.mark.parametrize("v", [np.zeros(3, ">f8"), np.zeros(3, np.complex128), "text", [1, 2],
                               2**70, (), np.zeros(3, object), np.ma.zeros((2, 2))], ids=repr)
def test_types_the_aot_module_never_takes_go_to_the_jit(v):
    assert dispatch.typekey(v) is None


def test_every_signature_the_suite_records_names_an_entry_kernel():
    table = json.loads(build.SIGNATURES.read_text())
    assert set(table) <= set(dispatch.ENTRY), set(table) - set(dispatch.ENTRY)
    assert set(dispatch.ENTRY) <= set(table), "an entry kernel the suite never calls"
    for keys in table.values():
        for key in keys:
            for arg in key:
                build.numba_type(dispatch._freeze(arg))  # every argument is a type


def only(table):
    """The one compiled function of a kernel's table."""
    (key,) = table.symbols
    return table.get(key)


@pytest.fixture(scope="module")
def small_build(tmp_path_factory):
    """Two kernels compiled ahead of time into a folder of the test's own."""
    if not HAS_CC:
        pytest.skip(build.cannot_build())
    out = tmp_path_factory.mktemp("aot")
    build.build(out_dir=out, only={"raymarch.max_pyramid", "intensity.count_lit_rays"},
                log=lambda *_: None)
    return out


@needs_cc
def test_a_small_build_loads_and_gives_the_jits_bits(small_build):
    tables, why = dispatch.load_tables(small_build)
    assert why is None
    assert set(tables) == {"raymarch.max_pyramid", "intensity.count_lit_rays"}
    z = np.random.default_rng(1).normal(size=(37, 53)) * 100
    z[3, 4] = np.nan
    aot = only(tables["raymarch.max_pyramid"])
    got, want = aot(z), dispatch.max_pyramid.jit(z)
    for a, b in zip(got[:3], want[:3]):
        np.testing.assert_array_equal(a, b)
    assert got[3] == want[3]
    # the AOT module is a module of its own: it loads no Numba (a fresh interpreter)
    so = next(small_build.glob("_aot_max_pyramid_*.so"))
    (symbol,) = tables["raymarch.max_pyramid"].symbols.values()
    code = (f"import importlib.util, sys, numpy as np\n"
            f"s = importlib.util.spec_from_file_location({so.name.split('.')[0]!r}, {str(so)!r})\n"
            f"m = importlib.util.module_from_spec(s); s.loader.exec_module(m)\n"
            f"print(m.{symbol}(np.zeros((4, 4)))[3], 'numba' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["3", "False"]


@needs_cc
def test_a_stale_or_foreign_build_is_not_loaded(small_build, tmp_path):
    for field, why in (("fingerprint", "stale"), ("module", "cannot")):
        copy = tmp_path / field
        shutil.copytree(small_build, copy)
        manifest = json.loads((copy / "_aot.json").read_text())
        if field == "fingerprint":
            for entry in manifest["kernels"].values():
                entry["fingerprint"] = "0" * 64
        else:
            manifest["kernels"]["raymarch.max_pyramid"]["module"] = "missing.so"
        (copy / "_aot.json").write_text(json.dumps(manifest))
        tables, reason = dispatch.load_tables(copy)
        assert tables == {} and reason.startswith(why), reason
    tables, reason = dispatch.load_tables(tmp_path / "nothing")
    assert tables == {} and reason.startswith("not built"), reason


@needs_cc
def test_the_gil_is_released_as_the_jits_nogil_does(small_build):
    """While the AOT kernel runs on another thread, this one keeps running Python (the tile
    pool relies on it): a kernel holding the GIL would let it count to almost nothing."""
    import threading

    tables, _ = dispatch.load_tables(small_build)
    aot = only(tables["raymarch.max_pyramid"])
    z = np.random.default_rng(2).normal(size=(1500, 1500))
    aot(z)
    worker = threading.Thread(target=lambda: [aot(z) for _ in range(12)])
    counted = 0
    worker.start()
    while worker.is_alive():
        counted += 1
    worker.join()
    assert counted > 20_000, counted


@needs_cc
def test_a_rebuild_under_a_running_process_never_pairs_old_names_with_new_modules(tmp_path):
    """A process that read the manifest before a rebuild (a new signature, the module
    replaced) runs the JIT for that kernel, never the new module's functions by the old
    table (they would take the wrong argument types)."""
    f64 = [["array", "float64", 2, "C", False]]
    f32 = [["array", "float32", 2, "C", False]]
    sigs = tmp_path / "sigs.json"
    build.write_signatures({"raymarch.max_pyramid": [f64]}, sigs, merge=False)
    out = tmp_path / "aot"
    out.mkdir()
    build.build(sigs, out, log=lambda *_: None, jobs=1)
    old, _ = dispatch.load_tables(out)
    build.write_signatures({"raymarch.max_pyramid": [f32, f64]}, sigs, merge=False)
    build.build(sigs, out, log=lambda *_: None, jobs=1)
    key = tuple(dispatch._freeze(k) for k in f64)
    assert old["raymarch.max_pyramid"].get(key) is None  # its module is gone: the JIT runs
    new, why = dispatch.load_tables(out)
    assert why is None and len(new["raymarch.max_pyramid"]) == 2
    z = np.arange(20.0).reshape(4, 5)
    np.testing.assert_array_equal(new["raymarch.max_pyramid"].get(key)(z)[0],
                                  dispatch.max_pyramid.jit(z)[0])
    # a module that is not the one the manifest names (truncated, replaced) is not loaded
    # (in a copy: this process has the module mapped)
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    (so,) = copy.glob("_aot_max_pyramid_*.so")
    so.write_bytes(so.read_bytes()[:20_000])
    again, why = dispatch.load_tables(copy)
    assert why is None and again["raymarch.max_pyramid"].get(key) is None


def test_the_fingerprint_follows_the_kernel_modules_a_module_imports(tmp_path):
    """Kernels compiled from a module that imports another module's helpers are stale when
    either changes; a module that imports neither is not."""
    for f in dispatch.HERE.glob("*.py"):
        shutil.copy(f, tmp_path / f.name)
    (tmp_path / "a.py").write_text("from . import listen_for_compiles\nfrom .b import helper\n")
    (tmp_path / "b.py").write_text("from . import (\n    c,  # more\n)\n")
    (tmp_path / "c.py").write_text("x = 1\n")
    assert dispatch.sources_of("a", tmp_path) == ["__init__", "a", "b", "build", "c"]
    before = {m: dispatch.fingerprint(m, tmp_path) for m in ("a", "raymarch")}
    (tmp_path / "c.py").write_text("x = 2\n")
    after = {m: dispatch.fingerprint(m, tmp_path) for m in ("a", "raymarch")}
    assert before["a"] != after["a"] and before["raymarch"] == after["raymarch"]
    # and this package's own: a kernel module that takes another's helper depends on it
    for module in {k.module for k in dispatch.ENTRY.values()}:
        src = (dispatch.HERE / f"{module}.py").read_text()
        for other in {k.module for k in dispatch.ENTRY.values()} - {module}:
            if f"from .{other} import" in src:
                assert other in dispatch.sources_of(module)


@needs_cc
def test_a_stale_kernel_is_no_miss_and_a_missing_signature_is(small_build, monkeypatch):
    tables, _ = dispatch.load_tables(small_build)
    monkeypatch.setattr(dispatch, "_LOG", "on")
    monkeypatch.setattr(dispatch, "MISSES", set())
    monkeypatch.setattr(dispatch, "_STATE", {"tables": tables, "why": None})
    monkeypatch.setattr(dispatch, "CALLS", {})
    try:
        for k in dispatch.ENTRY.values():
            k._table = None
        z = np.zeros((3, 4))
        dispatch.max_pyramid(z)  # built, this signature: no miss
        dispatch.max_pyramid(z.astype(np.float32))  # built, not this signature: a miss
        dispatch.sky_accumulate(np.zeros((2, 3)), False, np.zeros((2, 3)))  # not built
        assert {q for q, _ in dispatch.MISSES} == {"raymarch.max_pyramid"}
        assert len(dispatch.MISSES) == 1
    finally:
        for k in dispatch.ENTRY.values():
            k._table = None


def _current():
    dispatch.reset()
    return dispatch.aot_tables()


@needs_cc
def test_the_packages_module_is_built_and_current():
    """``make install`` builds it (``python -m demshade.kernels.build``); after editing a
    kernel, ``make test`` rebuilds it (a stale module is never loaded: see above)."""
    assert set(_current()) == set(dispatch.ENTRY), dispatch.status()
    assert dispatch.status().startswith("kernels: ahead-of-time"), dispatch.status()


@needs_cc
def test_a_kernel_module_edited_makes_only_its_kernels_stale(small_build, tmp_path, monkeypatch):
    copy = tmp_path / "edited"
    shutil.copytree(small_build, copy)
    real = dispatch.fingerprint
    monkeypatch.setattr(dispatch, "fingerprint",
                        lambda m: "edited" if m == "intensity" else real(m))
    tables, why = dispatch.load_tables(copy)
    assert why is None and set(tables) == {"raymarch.max_pyramid"}


def test_shade_v_says_where_the_kernels_come_from(runner, tmp_path, monkeypatch):
    args = ["shade", str(SAMPLE / "storml_elev_filled.tif"), "-o", str(tmp_path / "o.tif"), "-v"]
    res = runner.invoke(cli, args)
    assert res.exit_code == 0, res.output
    assert f"demshade: {dispatch.status()}" in res.output
    monkeypatch.setenv("DEMSHADE_KERNELS", "jit")
    dispatch.reset()
    try:
        res = runner.invoke(cli, [*args, "--overwrite"])
        assert "demshade: kernels: Numba JIT (the ahead-of-time modules are turned off" in res.output
    finally:
        monkeypatch.delenv("DEMSHADE_KERNELS")
        dispatch.reset()


def test_kernels_jit_turns_it_off(monkeypatch):
    monkeypatch.setenv("DEMSHADE_KERNELS", "jit")
    try:
        assert _current() == {}
        assert "turned off" in dispatch.status()
    finally:
        monkeypatch.delenv("DEMSHADE_KERNELS")
        dispatch.reset()


@needs_cc
def test_a_cli_run_with_the_module_loads_no_numba(tmp_path):
    if not _current():
        pytest.fail(dispatch.status())
    code = (f"import sys\nfrom demshade.cli.main import cli\n"
            f"for args in (['shade', {str(SAMPLE / 'rmnp_dem.tif')!r}, '-o', {str(tmp_path / 'a.tif')!r}],"
            f" ['sunhours', {str(SAMPLE / 'storml_elev_filled.tif')!r}, '-o', "
            f"{str(tmp_path / 'b.tif')!r}, '--date', '2026-03-01']):\n"
            f"    try:\n        cli.main([*args, '-q'], prog_name='demshade')\n"
            f"    except SystemExit as e:\n        assert e.code == 0, e.code\n"
            f"print('numba' in sys.modules)")
    env = {**os.environ, "DEMSHADE_KERNELS": ""}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split()[-1] == "False", out.stdout + out.stderr


def _both(monkeypatch, call):
    """``call()`` with the AOT module (where built), then with the JIT alone."""
    dispatch.reset()
    # every kernel current: a stale one would compare the JIT with itself
    assert set(dispatch.aot_tables()) == set(dispatch.ENTRY) or not HAS_CC, dispatch.status()
    aot = call()
    monkeypatch.setenv("DEMSHADE_KERNELS", "jit")
    dispatch.reset()
    try:
        jit = call()
    finally:
        monkeypatch.delenv("DEMSHADE_KERNELS")
        dispatch.reset()
    return aot, jit


def _terrain(seed=0, n=96):
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:n, 0:n] / n
    z = 400 * np.sin(6 * x) * np.cos(5 * y) + 60 * rng.normal(size=(n, n)).cumsum(0) / 10
    z[z.shape[0] // 3, z.shape[1] // 2] += 900  # a tower
    z[5:9, 70:75] = np.nan
    return z


SCENES = {
    "exact": dict(azimuth=135, altitude=20),
    "exact low sun": dict(azimuth=200, altitude=3, maxsearch=500),
    "exact lambert lights": dict(lights=[(315, 30), (15, 12, 0.5)], lambert=True),
    "analytic": dict(azimuth=315, altitude=8, rays=None),
    "sweep": dict(azimuth=45, altitude=10, method="sweep"),
    "march": dict(azimuth=280, altitude=15, method="march"),
    "reference": dict(azimuth=100, altitude=25, method="reference", maxsearch=200),
    "local": dict(azimuth=315, altitude=30, method="local"),
    "geographic": dict(azimuth=160, altitude=6, cellsize=(np.linspace(20, 30, 96), 30.0)),
    "curvature": dict(azimuth=90, altitude=2, curvature=True),
}


@pytest.mark.parametrize("scene", sorted(SCENES))
def test_aot_and_jit_give_the_same_bits(monkeypatch, scene):
    kw = {"cellsize": (25.0, 25.0), **SCENES[scene]}
    z = _terrain(len(scene))
    aot, jit = _both(monkeypatch, lambda: demshade.shade(z, workers=1, **kw))
    np.testing.assert_array_equal(aot, jit)


def test_aot_and_jit_give_the_same_bits_for_the_other_commands(monkeypatch):
    z = _terrain(3)
    cs = (25.0, 25.0)
    runs = {
        "horizons": lambda: demshade.horizons(z, cellsize=cs, directions=12),
        "sky": lambda: demshade.sky_view(z, cellsize=cs, directions=8),
        "hillshade": lambda: demshade.hillshade(z, cellsize=cs, mode="multidirectional"),
        "sun hours": lambda: demshade.sun_hours(z, cellsize=cs, lonlat=(-105.6, 40.3),
                                                date="2026-12-21"),
        "sun hours exact": lambda: demshade.sun_hours(z, cellsize=cs, lonlat=(-105.6, 40.3),
                                                      date="2026-03-20", every="30min",
                                                      quality="exact"),
    }
    for name, run in runs.items():
        aot, jit = _both(monkeypatch, run)
        np.testing.assert_array_equal(aot, jit, err_msg=name)
