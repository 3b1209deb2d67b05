"""clinterp throughput benchmarks (``python bench/run.py``, ``clinterp bench``).

- :mod:`bench.run`: the command (:func:`bench.run.main`), measuring, tables, JSON and Markdown.
- :mod:`bench.cases`: the cases, their data, baselines and documented flop counts.
- :mod:`bench.probe`: the device's multiply-add peak and copy bandwidth (``probe.cl``).

In a wheel this package is installed as ``clinterp.bench``.
"""
