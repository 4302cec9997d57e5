"""Numba kernels on plain arrays: metres, radians or tangents, grid units.

``raymarch``  the reference per-ray march (the oracle), the per-cell horizon march and
              the exact (bounded or plain) patch traces
``sweep``     the O(n) convex-hull horizon sweep
``intensity`` horizon angles to lit fractions (counted rays, analytic disc)
``sky``       sky-view sums of horizon angles
``hillshade`` gdaldem's hillshade (Horn / Zevenbergen-Thorne), also the Lambert term
``local``     the ``local`` method's one-unit raytraced slope (``local_rays``)
"""

import sys

#: Hillshade variants, in the hillshade kernel's code order.
MODES = ("standard", "combined", "multidirectional", "igor")
#: Gradient algorithms, in the hillshade kernel's code order.
GRADIENTS = ("horn", "zevenbergenthorne")

#: Set by the command line (a process of its own, running only demshade's kernels): Numba's
#: start-up then skips its probe of SciPy's BLAS. ``numba.np.arraymath`` imports
#: ``scipy.linalg`` (and with it ``numpy.f2py``) when it is first loaded, only to decide
#: whether jitted ``np.convolve`` and ``np.correlate`` use BLAS's dot or a plain loop (its
#: ``_HAVE_BLAS``; jitted ``np.dot`` probes again when it compiles, and still works); no
#: kernel here calls any of them. That is about 0.2 s of every run where SciPy is installed
#: (pvlib, a dependency, requires it). The library leaves a caller's Numba as it finds it;
#: a host that runs the ``cli`` group in its own process, before any kernel is loaded, gets
#: the plain loop in its own jitted ``np.convolve``.
SKIP_BLAS_PROBE = False
_BLAS = "scipy.linalg.cython_blas"

#: Callables run (no arguments) when Numba starts compiling a kernel in this process: a
#: cache miss (a first run, a new Numba or Python, a changed kernel), never a cache load.
#: The library only calls them; the CLI puts its "compiling kernels" line here.
on_compile: list = []

_LISTENING: list = []


def listen_for_compiles():
    """Register (once per process) the Numba event listener that calls :data:`on_compile`
    (each kernel module calls this; importing this package alone loads no Numba)."""
    if _LISTENING:
        return
    if SKIP_BLAS_PROBE:
        _lowerings_without_blas()
    from numba.core import event

    class _Compiling(event.Listener):
        def on_start(self, ev):
            fn = getattr(ev.data.get("dispatcher"), "py_func", None)
            if getattr(fn, "__module__", "").startswith(__name__ + "."):  # demshade's own
                for hook in list(on_compile):
                    hook()

        def on_end(self, ev):
            pass

    listener = _Compiling()
    event.register("numba:compile", listener)
    _LISTENING.append(listener)


def _lowerings_without_blas():
    """Import ``numba.np.arraymath`` (Numba imports it when it first loads a kernel) while
    SciPy's BLAS module cannot be imported, so that its probe finds none at once (see
    :data:`SKIP_BLAS_PROBE`). The block lasts for that one import: later imports of SciPy
    (pvlib's, say) are untouched."""
    if "numba.np.arraymath" in sys.modules or _BLAS in sys.modules:
        return  # loaded already: nothing to save
    sys.modules[_BLAS] = None  # "import scipy.linalg.cython_blas" raises ImportError
    try:
        import numba.np.arraymath  # noqa: F401
    except ImportError:
        pass  # Numba imports it again when it needs it, probe and all
    finally:
        if _BLAS in sys.modules and sys.modules[_BLAS] is None:
            del sys.modules[_BLAS]
