"""The design chart: where a caster shimmies, over eccentric length and speed.

``designs`` builds the designs (Table II, interpolated, times the --param values), ``sweep``
runs their points (simulate + judge) on local processes or a Dask cluster, ``cache`` keeps
the results on disk, ``speed_search`` refines the occurrence and persistence speeds and
finds the bistable band, ``chart`` assembles, writes and plots the chart, ``map2d`` maps two
design variables, ``inverse`` answers ``caster-bench design``. Its benchmarks are in
:mod:`caster_bench.perf`. The command is ``caster-bench chart`` (:mod:`caster_bench.cli.chart`).
"""
