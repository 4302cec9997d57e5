"""The ``demshade`` command line: a thin layer over :mod:`demshade.api`."""
