"""Numba kernels on plain arrays: metres, radians or tangents, grid units.

``raymarch``  the reference per-ray march (the oracle) and the per-cell horizon march
``sweep``     the O(n) convex-hull horizon sweep
``intensity`` horizon angles to lit fractions (counted rays, analytic disc)
"""
