"""The command line: ``python -m solver_lib solve | batch | hexmesh``.

:mod:`cli` parses and dispatches, :mod:`arguments` holds the flags ``solve`` and ``batch`` share
and the exit statuses, :mod:`hexmesh` is the ``hexmesh`` subcommand and ``solve --hex-out``,
:mod:`batch` runs ``solve`` over many meshes on Dask. Nothing below this package imports it.
"""
