"""How the report names a condition's K0: the commanded value, or for trials whose stiffness
changes within them (the results flag ``k0_varies``) their k0 schedule, as the tracking
figure labels its panels (:func:`schedule_label`).

The report's conditions stay axis x ``k0_nominal`` x delay (the first value of a schedule);
:class:`K0Labels` says how the figures and tables name the conditions that hold such trials,
and :meth:`K0Labels.note` says, in one line, what their APE is scored against.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import polars as pl

from dsest.errors import ConfigError
from dsest.ingest.synth.schedule import parse_schedule

__all__ = ["K0_VARIES", "K0Labels", "k0_labels", "schedule_label", "varying_trials"]

#: The results flag of an estimate whose trial's stiffness changes within it.
K0_VARIES = "k0_varies"


def schedule_label(text: str) -> str:
    """A k0 schedule for people: ``60>120@30`` -> ``60→120 N/m at 30 s``.

    Ramps show their span (``at 20–40 s``); text that is not a schedule is kept.
    """
    try:
        sched = parse_schedule(text, key="k0_schedule")
    except ConfigError:
        return text
    if sched.constant:
        return f"{sched.initial:g} N/m"
    values = "→".join(f"{v:g}" for v in sched.values)
    times = ", ".join(
        f"{c.start_s:g} s" if c.start_s == c.end_s else f"{c.start_s:g}–{c.end_s:g} s"
        for c in sched.changes
    )
    return f"{values} N/m at {times}"


def _constant(k0: float | None) -> str:
    return "n/a" if k0 is None else f"{k0:g} N/m"


@dataclass(frozen=True)
class K0Labels:
    """The K0 names of a report's trials and conditions.

    ``trials``: trial id -> the label of a trial whose stiffness varies (its schedule, or
    ``varying from 60 N/m`` when the report has no schedule for it); ``conditions``:
    (axis, k0_nominal) -> the label of a condition that holds such trials (its labels
    joined with ``+``, a constant K0 first); ``constant``: per such condition, how many
    of its trials have a constant stiffness. Conditions and trials not in them are
    named by their K0 as before.
    """

    trials: Mapping[str, str] = field(default_factory=dict)
    conditions: Mapping[tuple[str, float | None], str] = field(default_factory=dict)
    constant: Mapping[tuple[str, float | None], int] = field(default_factory=dict)

    def __bool__(self) -> bool:
        return bool(self.trials)

    def varies(self, axis: str, k0: float | None) -> bool:
        """Whether the condition (axis, k0_nominal) holds trials whose stiffness varies."""
        return (str(axis), k0) in self.conditions

    def k0(self, axis: str, k0: float | None) -> str:
        """The condition's K0 with its unit: ``60 N/m``, ``60→120 N/m at 30 s``."""
        return self.conditions.get((str(axis), k0), _constant(k0))

    def cell(self, axis: str, k0: float | None) -> str:
        """The condition's K0 in a table column headed "K0 (N/m)": ``60``, or its label."""
        label = self.conditions.get((str(axis), k0))
        if label is not None:
            return label
        return "n/a" if k0 is None else f"{k0:g}"

    def trial_cell(self, trial_id: str, k0: float | None) -> str:
        """A trial's K0 in a table column headed "K0 (N/m)": ``60``, or its schedule."""
        label = self.trials.get(trial_id)
        if label is not None:
            return label
        return "n/a" if k0 is None else f"{k0:g}"

    def title(self, axis: str, k0: float | None, delay_s: float | None = None) -> str:
        """A panel's title: :func:`~dsest.stats.compare.condition_label`, with the label of
        a condition whose trials' stiffness varies."""
        # start-up time: dsest.stats.compare loads scipy.stats (0.5 s); tables need not.
        from dsest.stats.compare import condition_label

        label = self.conditions.get((str(axis), k0))
        if label is None:
            return condition_label(axis, k0, delay_s)
        parts = [f"{str(axis).upper()} axis", f"K0 = {label}"]
        if delay_s is not None:
            parts.append(f"δ = {delay_s * 1000:g} ms")
        return ", ".join(parts)

    def relabel(self, text: str) -> str:
        """``text`` (a statistics note) with each labelled condition's
        :func:`~dsest.stats.compare.condition_label` replaced by its :meth:`title`."""
        # start-up time: dsest.stats.compare loads scipy.stats (0.5 s); tables need not.
        from dsest.stats.compare import condition_label

        for axis, k0 in self.conditions:
            text = text.replace(condition_label(axis, k0), self.title(axis, k0))
        return text

    def note(self) -> str | None:
        """The report's line on these trials (None without any)."""
        # start-up time: dsest.stats.compare loads scipy.stats (0.5 s); tables need not.
        from dsest.stats.compare import condition_label

        if not self.trials:
            return None
        names = sorted(set(self.trials.values()))
        text = (
            f"{len(self.trials)} trial(s) have a stiffness that changes within the trial "
            f"(flag {K0_VARIES}: {'; '.join(names)}); the report names their K0 by it. "
            "Their k̂ is one stiffness fitted over the whole trial and their APE and "
            "signed error are against the whole-trial reference fit k_ref, not against "
            "k0 at each moment: dsest track, then dsest report --tracks, follows the "
            "change"
        )
        mixed = [
            f"{condition_label(axis, k0)} ({n} constant)"
            for (axis, k0), n in self.constant.items()
            if n
        ]
        if mixed:
            text += (
                "; pooled in the statistics with trials of constant stiffness of the "
                f"same axis and initial K0: {', '.join(mixed)}"
            )
        return text


def varying_trials(frame: pl.DataFrame) -> set[str]:
    """The trial ids of ``frame`` (results rows) with the flag ``k0_varies`` on a row."""
    if "flags" not in frame.columns or frame.height == 0:
        return set()
    flags = frame["flags"]
    if isinstance(flags.dtype, pl.List):
        hit = flags.cast(pl.List(pl.String)).list.contains(K0_VARIES)
    else:
        hit = flags.cast(pl.String).str.split(",").list.contains(K0_VARIES)
    return set(frame.filter(hit.fill_null(False))["trial_id"].to_list())


def k0_labels(frame: pl.DataFrame, schedules: Mapping[str, str | None] | None = None) -> K0Labels:
    """The K0 names of the trials and conditions of ``frame`` (results rows: ``trial_id``,
    ``axis``, ``k0_nominal``, ``flags``, and ``k0_schedule`` when the samples gave it).

    ``schedules``: trial id -> k0 schedule text from elsewhere (a tracks file). A trial
    flagged ``k0_varies`` is named by its schedule (:func:`schedule_label`), else
    ``varying from <k0_nominal> N/m``.
    """
    varying = varying_trials(frame)
    if not varying:
        return K0Labels()
    known = dict(schedules or {})
    cols = ["trial_id", "axis", "k0_nominal"]
    if "k0_schedule" in frame.columns:
        cols.append("k0_schedule")
    per_trial = frame.select(cols).unique("trial_id", keep="first", maintain_order=True)
    trials: dict[str, str] = {}
    members: dict[tuple[str, float | None], set[str]] = {}
    constant: dict[tuple[str, float | None], int] = {}
    for r in per_trial.iter_rows(named=True):
        key = (str(r["axis"]), r["k0_nominal"])
        if r["trial_id"] in varying:
            text = r.get("k0_schedule") or known.get(r["trial_id"])
            label = (
                schedule_label(str(text)) if text else f"varying from {_constant(r['k0_nominal'])}"
            )
            trials[r["trial_id"]] = label
            members.setdefault(key, set()).add(label)
        else:
            constant[key] = constant.get(key, 0) + 1
    conditions = {}
    for key, labels in members.items():
        names = sorted(labels)
        if constant.get(key):
            names.insert(0, _constant(key[1]))
        conditions[key] = " + ".join(names)
    return K0Labels(trials, conditions, {k: constant.get(k, 0) for k in members})
