"""The study side of ``dsest estimate`` and ``dsest track``: a folder or glob of trials
files in, a folder of results (tracks) out, on an engine (options and the call; the work
is in dsest.jobs.study)."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import click

from dsest.cli.common import FC, add_options, echo_err, info, job_context, line
from dsest.engine import SLURM_DEFAULTS, EngineSpec
from dsest.errors import ConfigError

if TYPE_CHECKING:
    from dsest.jobs.estimate import EstimateConfig
    from dsest.jobs.track import TrackConfig

__all__ = [
    "STUDY_PARAMETERS",
    "check_single_file",
    "engine_options",
    "engine_spec",
    "is_study",
    "output_option",
    "run_study",
    "study_options",
]


#: The options :func:`study_options` adds (parameter names, as in EngineSpec, plus force).
STUDY_PARAMETERS = (
    "scheduler",
    "workers",
    "cores_per_worker",
    "memory",
    "walltime",
    "queue",
    "force",
)


def output_option(f: FC) -> FC:
    """``-o/--output``: a results file for one trials file, a results folder for a study."""
    return click.option(
        "-o",
        "--output",
        required=True,
        metavar="PATH",
        help="Results file (format by extension: .parquet, .arrow, .csv, .mat; - for an "
        "Arrow IPC stream on stdout, never to a terminal); a results folder when "
        "TRIALS is a folder or a glob.",
    )(f)


def engine_options(force_help: str | None) -> Callable[[FC], FC]:
    """``--scheduler`` and the SLURM options, and ``--force`` with the help ``force_help``
    (None: no ``--force``, for a command that is not incremental)."""

    def add(f: FC) -> FC:
        """Add the engine options to the click command ``f``."""
        slurm = "With --scheduler slurm: "
        options: list[Callable[[FC], FC]] = [
            click.option(
                "--scheduler",
                "scheduler",
                default=EngineSpec.scheduler,
                show_default=True,
                metavar="local|dask://HOST:PORT|slurm",
                help="Where a study's files are processed, one task per file (a file "
                "of more than 10 M samples, about 200 MB: one per group of its "
                "trials of about 10 M samples): "
                "'local' (processes on this machine, --jobs of them), the workers "
                "of a running dask.distributed scheduler, or SLURM jobs "
                "(dask-jobqueue). The results do not depend on it.",
            ),
            click.option(
                "--workers",
                "workers",
                type=click.IntRange(min=1),
                default=None,
                help=f"{slurm}SLURM jobs to submit [default: {SLURM_DEFAULTS['workers']}].",
            ),
            click.option(
                "--cores-per-worker",
                "cores_per_worker",
                type=click.IntRange(min=1),
                default=None,
                help=f"{slurm}cores per job, one task at a time on each "
                f"[default: {SLURM_DEFAULTS['cores_per_worker']}].",
            ),
            click.option(
                "--memory",
                "memory",
                default=None,
                metavar="SIZE",
                help=f"{slurm}memory per job, e.g. 4GB or 500MB "
                f"[default: {SLURM_DEFAULTS['memory']}].",
            ),
            click.option(
                "--walltime",
                "walltime",
                default=None,
                metavar="HH:MM:SS",
                help=f"{slurm}time limit per job [default: {SLURM_DEFAULTS['walltime']}].",
            ),
            click.option(
                "--queue",
                "queue",
                default=None,
                metavar="PARTITION",
                help=f"{slurm}the SLURM partition [default: the site's].",
            ),
        ]
        if force_help is not None:
            options.append(click.option("--force", "force", is_flag=True, help=force_help))
        return add_options(f, options)

    return add


#: ``--scheduler``, the SLURM options and ``--force``: a study's (a folder or glob).
study_options = engine_options(
    "Process every file of the study again, even those whose output is up to date."
)


def is_study(trials: str) -> bool:
    """Whether TRIALS names a study (a folder, or a glob that is not a file)."""
    from dsest.dataset import is_dataset  # numpy, pyarrow: not for --help

    return is_dataset(trials)


def engine_spec(jobs: int, study: dict[str, Any]) -> EngineSpec:
    """The engine of the study options (ConfigError for a bad combination)."""
    return EngineSpec(jobs=jobs, **{k: v for k, v in study.items() if k != "force"})


def check_single_file(study: dict[str, Any]) -> None:
    """Refuse the study options for one trials file (they would do nothing)."""
    given = [
        k
        for k in STUDY_PARAMETERS
        if study.get(k) not in (None, False)
        and not (k == "scheduler" and study[k] == EngineSpec.scheduler)
    ]
    if given:
        raise ConfigError(
            "applies to a study (TRIALS a folder or a glob of trials files); "
            "one file is processed here, and always in full",
            key=given[0],
        )


def run_study(
    job: str,
    trials: str,
    output: str,
    config: EstimateConfig | TrackConfig,
    jobs: int,
    study: dict[str, Any],
    follow: bool = False,
) -> None:
    """Run ``dsest JOB STUDY -o FOLDER/`` (``estimate`` or ``track``) and say what it did."""
    from dsest.jobs.study import run_study as run  # numpy, pyarrow: not for --help

    if follow:
        raise ConfigError("follows one file or stdin, not a study", key="follow")
    spec = engine_spec(jobs, study)

    def error(message: str) -> None:
        echo_err(line(f"error: {message}"))  # escaped, and a closed stderr is no stop

    summary = run(
        job,
        trials,
        output,
        config,
        job_context(job),
        spec,
        force=bool(study.get("force")),
        error=error,
    )
    done = "estimated" if job == "estimate" else "tracked"
    info(
        f"{job}: {summary.files} files ({summary.estimated} {done}, "
        f"{summary.skipped} up to date), {summary.trials} trials x "
        f"{len(config.methods)} methods -> {output} ({summary.seconds:.1f} s)"
    )
