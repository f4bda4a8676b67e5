"""dsest.jobs: what each command does, between its files and the pure numerical code.

A job opens its inputs (:mod:`dsest.tableio`), validates them against the
schema, calls the pure numerical packages and writes its output with
provenance. The click commands in :mod:`dsest.cli` only parse options and call
one job function.
"""

#: The jobs are this package's modules (``dsest.jobs.estimate``, …); it exports no names.
__all__: list[str] = []
