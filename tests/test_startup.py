"""Start-up (#15) and the first run (#13): help and version load no numpy, rasterio, numba,
pvlib or dask; the package's public names and the CLI's commands are imported on first use
and all resolve; a first run with an empty Numba cache says that it compiles, on a terminal
only, and a second run does not."""

import json
import os
import pty
import select
import subprocess
import sys

import numpy as np
import pytest

import demshade
from demshade.cli import base
from demshade.cli.main import COMMANDS, cli

from conftest import write_tif

HEAVY = ("numpy", "rasterio", "numba", "pvlib", "dask", "distributed", "scipy", "pandas")

# runs the CLI in a fresh interpreter, once per argument list (JSON), then prints which heavy
# modules it had loaded and each run's exit code
PROBE = """
import json, sys
from demshade.cli.main import cli
codes = []
for args in json.loads(sys.argv[1]):
    try:
        cli.main(args, prog_name="demshade")
    except SystemExit as e:
        codes.append(str(e.code))
heavy = sorted(m for m in {heavy!r} if m in sys.modules)
print("LOADED", ",".join(heavy), "EXIT", ",".join(codes))
"""


def probe(*runs):
    res = subprocess.run([sys.executable, "-c", PROBE.format(heavy=HEAVY), json.dumps(runs)],
                         capture_output=True, text=True, check=True)
    last = res.stdout.strip().splitlines()[-1]
    assert last.startswith("LOADED"), res.stdout + res.stderr
    _, loaded, _, codes = last.split(" ")
    return loaded, codes.split(","), res.stdout


HELP_RUNS = [["--help"], ["shade", "--help"], *([c, "-h"] for c in COMMANDS)]


def test_help_and_version_load_no_heavy_module():
    for runs in (["--version"],), HELP_RUNS:  # --version exits first: a process of its own
        loaded, codes, out = probe(*runs)
        assert codes == ["0"] * len(runs), out
        assert loaded == "", f"{runs} imported {loaded}"


def test_a_run_still_loads_what_it_needs(tmp_path, monkeypatch):
    """The probe can fail: a command that runs does import them (Numba: on the JIT path;
    with the ahead-of-time kernels, see test_kernels_aot)."""
    monkeypatch.setenv("DEMSHADE_KERNELS", "jit")
    src = tmp_path / "dem.tif"
    write_tif(src, np.arange(12.0).reshape(3, 4))
    loaded, codes, out = probe(["hillshade", str(src), "-o", str(tmp_path / "hs.tif"), "-q"])
    assert codes == ["0"], out
    assert {"numpy", "rasterio", "numba"} <= set(loaded.split(",")), loaded


def test_help_lists_every_command_with_its_own_short_help(runner):
    res = runner.invoke(cli, ["--help"])
    assert res.exit_code == 0, res.output
    listed = res.output.split("Commands:")[1]
    rows = dict(line.split(None, 1) for line in listed.strip().splitlines())
    assert sorted(rows) == sorted(COMMANDS)
    for name, (_module, _attr, short) in COMMANDS.items():
        command = cli.commands[name]  # imports the command's module now
        assert command.name == name
        # the table that --help shows without importing anything is the command's own text
        assert command.get_short_help_str(limit=200) == short, name
        assert rows[name].strip() == short, name


def test_commands_mapping_behaves_like_a_dict():
    names = list(cli.commands)
    assert names == list(COMMANDS)
    assert len(cli.commands) == len(COMMANDS)
    assert "shade" in cli.commands and "nope" not in cli.commands
    with pytest.raises(KeyError):
        cli.commands["nope"]


def test_a_mistyped_command_suggests_the_right_one(runner):
    res = runner.invoke(cli, ["shad"])
    assert res.exit_code == 2
    assert "No such command 'shad'" in res.output and "'shade'" in res.output


def test_every_public_name_resolves():
    assert "__version__" in demshade.__all__
    for name in demshade.__all__:
        assert getattr(demshade, name) is not None, name
    from demshade import Options, shade, sky_view  # noqa: F401
    assert demshade.shade.__module__ == "demshade.api"
    assert set(demshade.__all__) <= set(dir(demshade))
    assert demshade.api.shade is demshade.shade  # submodules still resolve as attributes
    with pytest.raises(AttributeError):
        demshade.no_such_name  # noqa: B018
    with pytest.raises(ImportError):
        from demshade import no_such_name  # noqa: F401


def test_star_import_gives_all():
    ns = {}
    exec("from demshade import *", ns)
    assert set(demshade.__all__) <= set(ns)


def test_python_m_demshade_version():
    res = subprocess.run([sys.executable, "-m", "demshade", "--version"], capture_output=True,
                         text=True)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == f"demshade, version {demshade.__version__}"


def run_on_terminal(args, env):
    """Run ``args`` with stderr on a pseudo-terminal; returns (exit code, stderr text)."""
    master, slave = pty.openpty()
    proc = subprocess.Popen(args, stderr=slave, stdout=subprocess.DEVNULL, env=env)
    os.close(slave)
    out = b""
    while True:
        ready, _, _ = select.select([master], [], [], 0.1)
        if ready:
            try:
                chunk = os.read(master, 4096)
            except OSError:  # the child closed the terminal
                break
            if not chunk:
                break
            out += chunk
        elif proc.poll() is not None:
            break
    os.close(master)
    return proc.wait(), out.decode(errors="replace")


def test_a_first_run_says_it_compiles_on_a_terminal_only(tmp_path):
    src = tmp_path / "dem.tif"
    write_tif(src, np.add.outer(np.arange(20.0), np.arange(30.0)) * 3.0)
    cmd = [sys.executable, "-m", "demshade", "hillshade", str(src), "--overwrite", "-o"]

    def env(cache):  # the JIT path (the ahead-of-time kernels never compile)
        return {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / cache), "DEMSHADE_KERNELS": "jit"}

    # first run, on a terminal: said once
    code, err = run_on_terminal([*cmd, str(tmp_path / "a.tif")], env("cache1"))
    assert code == 0, err
    assert err.count(base.COMPILING) == 1, err
    # the kernels are cached now: nothing to say
    code, err = run_on_terminal([*cmd, str(tmp_path / "b.tif")], env("cache1"))
    assert code == 0, err
    assert base.COMPILING not in err, err


class Recording(list):
    """``kernels.on_compile`` that keeps every hook ever put in it."""

    def __init__(self):
        super().__init__()
        self.seen = []

    def append(self, hook):
        self.seen.append(hook)
        super().append(hook)


@pytest.mark.parametrize("terminal, quiet, installed", [(True, False, True), (True, True, False),
                                                       (False, False, False)])
def test_the_notice_is_installed_on_a_terminal_without_q(tmp_path, monkeypatch, runner,
                                                         terminal, quiet, installed):
    from demshade import kernels

    src = tmp_path / "dem.tif"
    write_tif(src, np.add.outer(np.arange(20.0), np.arange(30.0)))
    hooks = Recording()
    monkeypatch.setattr(kernels, "on_compile", hooks)
    monkeypatch.setattr(base, "stderr_is_terminal", lambda: terminal)
    res = runner.invoke(cli, ["hillshade", str(src), "-o", str(tmp_path / "hs.tif"),
                              *(["-q"] if quiet else [])])
    assert res.exit_code == 0, res.output
    assert len(hooks.seen) == (1 if installed else 0)
    assert list(hooks) == []  # removed when the command ends


def test_the_notice_is_said_once_and_only_for_demshade_kernels(monkeypatch, capsys):
    """In process: the listener calls the hooks for demshade's kernels, not for another
    library's Numba functions; the CLI's hook says its line once however often it is
    called."""
    import numba

    from demshade import kernels
    from demshade.kernels import intensity  # noqa: F401  (registers the listener)

    calls = []
    monkeypatch.setattr(kernels, "on_compile", [lambda: calls.append(1)])
    numba.njit(lambda x: x + 1.0)(1.0)  # not demshade's: no call
    assert calls == []
    notice = base.compiling_notice()
    notice()
    notice()
    assert capsys.readouterr().err.count(base.COMPILING) == 1


BLAS_PROBE = """
import sys
{setup}
import numba.np.arraymath as am
import scipy.linalg.cython_blas  # importable afterwards: the block is lifted
print("BLAS", am._HAVE_BLAS, "scipy.linalg" in sys.modules)
"""


def _blas(setup: str) -> tuple[str, str]:
    res = subprocess.run([sys.executable, "-c", BLAS_PROBE.format(setup=setup)],
                         capture_output=True, text=True, check=True,
                         env={**os.environ, "DEMSHADE_KERNELS": "jit"})  # the JIT path
    _, have, linalg = res.stdout.strip().splitlines()[-1].split(" ")
    return have, linalg


def test_a_cli_run_skips_numbas_scipy_blas_probe_and_the_library_does_not(tmp_path):
    """A shade run from the command line loads no ``scipy.linalg`` (Numba's probe for jitted
    ``np.dot``, about 0.2 s, is skipped; no kernel uses it); the library, imported by a
    caller, leaves that caller's Numba as it would be without demshade."""
    pytest.importorskip("scipy.linalg")
    src = tmp_path / "dem.tif"
    write_tif(src, np.arange(12.0).reshape(3, 4) * 50.0)
    run = (f"from demshade.cli.main import cli\n"
           f"try:\n    cli.main(['shade', {str(src)!r}, '-o', {str(tmp_path / 'o.tif')!r}, "
           f"'-q'], prog_name='demshade')\nexcept SystemExit as e:\n    assert e.code == 0\n"
           f"assert 'scipy.linalg' not in sys.modules")
    assert _blas(run) == ("False", "True")
    lib = (f"import demshade\n"
           f"demshade.shade_file({str(src)!r}, {str(tmp_path / 'p.tif')!r})")
    assert _blas(lib) == ("True", "True")
