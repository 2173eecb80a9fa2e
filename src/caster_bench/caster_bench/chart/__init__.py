"""The design chart (issue 5): where a caster shimmies, over eccentric length and speed.

``designs`` builds the designs (Table II, interpolated, times the --param values), ``sweep``
runs their points (simulate + judge) on local processes or a Dask cluster, ``cache`` keeps
the results on disk, ``occurrence`` refines the occurrence speed and finds the bistable band,
``chart`` assembles, writes and plots the chart, ``bench`` times it against a plain loop.
The command is ``caster-bench chart`` (:mod:`caster_bench.cli.chart`).
"""
