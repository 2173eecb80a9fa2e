"""Benchmarks: each times a tool against a plain baseline run side by side in one process.

- :mod:`.machine`: the machine a figure was measured on;
- :mod:`.timing`: the best wall time of repeated calls;
- :mod:`.chart_baseline`: the chart against a plain simulate() loop (``chart --benchmark``);
- :mod:`.map_baseline`: the design map and ``design --vary`` against brute force
  (``chart --x ... --y ... --benchmark``, ``design --vary ... --benchmark``);
- :mod:`.dask_sweep`: a large sweep on Dask, throughput per core (``chart --benchmark-dask``).
"""
