"""The jobs' default parameters: workers, the report's tests and figures, the plan's and
the sweep's.

Plain values and no imports, so that the command line takes its option defaults (and
the defaults its help states) from here without loading numpy. The jobs' configurations
and functions that use them import them from here: :class:`dsest.jobs.report.ReportConfig`,
:class:`dsest.jobs.plan.PlanSpec` and :func:`dsest.jobs.plan.plan`,
:func:`dsest.jobs.sweep.sweep`, and every job's ``jobs``.
"""

from __future__ import annotations

__all__ = [
    "DEFAULT_ALPHA",
    "DEFAULT_JOBS",
    "DEFAULT_P_ADJUST",
    "DEFAULT_PLAN_AXIS",
    "DEFAULT_PLAN_DELAY_S",
    "DEFAULT_PLAN_DPI",
    "DEFAULT_PLAN_EXPERIMENTS",
    "DEFAULT_PLAN_METHOD",
    "DEFAULT_PLAN_POWER",
    "DEFAULT_PLAN_REPEATS",
    "DEFAULT_REPORT_DPI",
    "DEFAULT_SWEEP_DPI",
    "DEFAULT_TEST",
    "DEFAULT_VECTOR",
]

#: Default number of parallel workers of a job (1: the work runs in this process). The
#: output never depends on it.
DEFAULT_JOBS = 1

#: Default test between estimators within a condition: the paper's rank-sum test.
DEFAULT_TEST = "rank-sum"

#: Default significance level of the report's marks and claims, and of the plan's test.
DEFAULT_ALPHA = 0.05

#: Default p of the report's better/worse marks: unadjusted (the paper's rule).
DEFAULT_P_ADJUST = "none"

#: Default format of the report figures' vector copy.
DEFAULT_VECTOR = "pdf"

#: Default resolution of the report's PNG figures (dots per inch).
DEFAULT_REPORT_DPI = 300

#: Default estimator whose k_hat a plan compares (the paper's method).
DEFAULT_PLAN_METHOD = "nwls"

#: Default power a plan aims at.
DEFAULT_PLAN_POWER = 0.8

#: Default one-way delay of a plan's trials, in seconds.
DEFAULT_PLAN_DELAY_S = 0.0

#: Default repeat counts per stiffness a plan tries: every count from 2 to 20.
DEFAULT_PLAN_REPEATS: tuple[int, ...] = tuple(range(2, 21))

#: Default number of simulated experiments per point of a plan (its Monte Carlo sample).
DEFAULT_PLAN_EXPERIMENTS = 200

#: Default axis of the H-MAN a plan's trials use.
DEFAULT_PLAN_AXIS = "x"

#: Default resolution of the plan's figure (dots per inch).
DEFAULT_PLAN_DPI = 200

#: Default resolution of the sweep's figures (dots per inch).
DEFAULT_SWEEP_DPI = 200
