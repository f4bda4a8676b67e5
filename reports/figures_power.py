"""The figure of ``dsest plan``: power.png, the power curve with its intervals."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Protocol

import numpy as np

from dsest.reports import style
from dsest.stats.power import PowerPoint


class PowerQuestion(Protocol):
    """What a plan asks, as the figure names it (:class:`dsest.jobs.plan.PlanSpec` is one):
    the change ``k_from`` -> ``k_to`` (N/m) at one-way delay ``delay_s`` (s), by ``method``,
    the repeat counts tried, the power aimed at and the test's level."""

    @property
    def k_from(self) -> float: ...

    @property
    def k_to(self) -> float: ...

    @property
    def delay_s(self) -> float: ...

    @property
    def method(self) -> str: ...

    @property
    def repeats(self) -> tuple[int, ...]: ...

    @property
    def target(self) -> float: ...

    @property
    def alpha(self) -> float: ...


def power_figure(
    question: PowerQuestion, points: Mapping[float, Sequence[PowerPoint]], png: Path, dpi: int
) -> None:
    """power.png: power against repeats per stiffness, one line per trial length (against the
    trial length when one repeat count is tried), the interval as error bars, the target
    as a dashed line. ``points``: the power points per trial length (s), in the order
    drawn."""
    with style.rc_context():
        fig = style.grid_figure(3.4, 2.4, style.Margins(left=0.5, right=0.1, bottom=0.45, top=0.25))
        ax = fig.add_subplot(1, 1, 1)
        colour = style.colour(question.method)
        by_length = len(question.repeats) == 1 and len(points) > 1
        if by_length:
            x = list(points)
            ps = [points[d][0] for d in x]
            ax.errorbar(
                x,
                [p.power for p in ps],
                yerr=_bars(ps),
                fmt="o-",
                color=colour,
                capsize=2,
                markersize=3,
                label=f"{question.repeats[0]} repeats",
            )
            ax.set_xlabel("trial length (s)")
        else:
            shades = np.linspace(0.0, 0.5, len(points))
            for amount, (duration, curve) in zip(shades, points.items(), strict=True):
                ax.errorbar(
                    [p.n for p in curve],
                    [p.power for p in curve],
                    yerr=_bars(curve),
                    fmt="o-",
                    color=style.shade(question.method, float(amount)),
                    capsize=2,
                    markersize=3,
                    label=f"{duration:g} s trials",
                )
            ax.set_xlabel("repeats per stiffness")
        ax.axhline(question.target, color="#7F7F7F", linestyle="--", linewidth=0.8)
        ax.set_ylim(-0.02, 1.02)
        ax.set_ylabel(f"power (rank-sum, alpha {question.alpha:g})")
        ax.set_title(
            f"{question.k_from:g} -> {question.k_to:g} N/m, "
            f"{question.delay_s * 1000:g} ms, {style.label(question.method)}"
        )
        ax.legend(frameon=False, loc="lower right")
        style.save(fig, png, None, dpi)


def _bars(points: Sequence[PowerPoint]) -> np.ndarray:
    """The error bars of ``points``: shape (2, n), the power's distance to each end of its
    interval."""
    return np.array([[p.power - p.low for p in points], [p.high - p.power for p in points]])


__all__ = ["PowerQuestion", "power_figure"]
