"""clinterp throughput benchmarks (``python bench/run.py``, ``clinterp bench``).

- :mod:`bench.run`: the command (:func:`bench.run.main`), measuring, tables, JSON and Markdown.
- :mod:`bench.cases`: the cases, their data, baselines and documented flop counts.
- :mod:`bench.probe`: the device's multiply-add peak and copy bandwidth (``probe.cl``).
- :mod:`bench._common`: what the benchmark scripts share (alternating timed calls, rate
  formatting, ``--markdown`` / ``--json``).
- The scripts of the later issues, each comparing clinterp with its peer in one run:
  ``files.py``, ``field.py``, ``fit.py``, ``dask.py``, ``bspline_extra.py`` (NURBS curves vs
  geomdl, periodic vs scipy), ``nurbs.py`` (NURBS surfaces vs geomdl), ``design_matrix.py``,
  ``piecewise.py`` (vs BPoly, rational Bezier vs geomdl), ``grid.py`` (vs
  RegularGridInterpolator).

In a wheel this package is installed as ``clinterp.bench``.
"""
