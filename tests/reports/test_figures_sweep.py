"""``dsest.reports.figures_sweep``: a sweep's failed configurations are drawn (an x at their
level with a legend entry per reason, ``ran/all`` above a level where some failed, no
point where all failed), never left out of a silently shorter line."""

import numpy as np
import polars as pl
import pytest

from dsest.reports import figures_sweep, style

METHODS = ["ols", "nwls"]


def summary_rows(levels, failed):
    """The rows a sweep draws (dsest.jobs.sweep.summary_rows): per method, one of each
    configuration of ``levels`` (delay, k); a ``failed`` one has its ``reason`` and no APE."""
    rows = []
    for index, (delay, k) in enumerate(levels):
        bad = (delay, k) in failed
        for m in METHODS:
            rows.append(
                {
                    "config": index,
                    "protocol.delays_s": delay,
                    "coupling.k": k,
                    "method": m,
                    "ape_median": None if bad else 5.0 + k / 100 + delay,
                    "signed_median": None if bad else 1.0,
                    "reason": "unstable" if bad else None,
                }
            )
    return pl.DataFrame(
        rows,
        schema={
            "config": pl.Int64,
            "protocol.delays_s": pl.Float64,
            "coupling.k": pl.Float64,
            "method": pl.String,
            "ape_median": pl.Float64,
            "signed_median": pl.Float64,
            "reason": pl.String,
        },
    )


def test_the_sweep_draws_these_rows(tmp_path):
    from dsest.jobs.sweep import summary_rows as of_sweep

    results = pl.DataFrame(
        {
            "config": [0, 0, 1],
            "coupling.k": [100.0, 100.0, 400.0],
            "status": ["ok", "ok", "failed"],
            "error": [None, None, "the dyad diverges on axis x"],
            "method": ["ols", "nwls", None],
            "ape_median": [5.0, 6.0, None],
            "signed_median": [1.0, 1.0, None],
        }
    )
    rows = of_sweep(results, METHODS)
    assert rows.select("config", "method", "reason").rows() == [
        (0, "ols", None),
        (0, "nwls", None),
        (1, "ols", "unstable"),
        (1, "nwls", "unstable"),
    ]


@pytest.fixture
def drawn(monkeypatch):
    """The figure sweep_figure saves (its axes), instead of a PNG."""
    figures = []
    monkeypatch.setattr(style, "save", lambda fig, png, vector, dpi: figures.append(fig))
    return figures


def test_failed_configurations_are_marked_at_their_level_with_how_many_ran(drawn, tmp_path):
    levels = [(d, k) for d in (0.0, 0.16) for k in (100.0, 200.0, 300.0, 400.0)]
    rows = summary_rows(levels, {(0.16, 300.0), (0.16, 400.0)})
    figures_sweep.sweep_figure(rows, "coupling.k", METHODS, tmp_path / "f.png")
    (ax,) = drawn[0].axes
    marks = [line for line in ax.lines if line.get_marker() == "x"]
    assert len(marks) == 1 and marks[0].get_label() == "failed (unstable)"
    assert list(marks[0].get_xdata()) == [300.0, 400.0]
    assert list(marks[0].get_ydata()) == [0.0, 0.0]
    notes = {round(t.xy[0]): t.get_text() for t in ax.texts}
    assert notes == {300: "1/2", 400: "1/2"}
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels[:2] == ["OLS", "NWLS"] and "failed (unstable)" in labels
    assert any("configurations that ran" in label for label in labels)


def test_a_level_where_all_failed_has_no_point_and_breaks_the_line(drawn, tmp_path):
    levels = [(0.16, k) for k in (100.0, 200.0, 350.0)]
    rows = summary_rows(levels, {(0.16, 200.0)})
    figures_sweep.sweep_figure(rows, "coupling.k", METHODS, tmp_path / "f.png")
    (ax,) = drawn[0].axes
    (nwls,) = [line for line in ax.lines if line.get_label() == "NWLS"]
    assert list(nwls.get_xdata()) == [100.0, 200.0, 350.0]
    assert np.isnan(nwls.get_ydata()[1]) and not np.isnan(nwls.get_ydata()[[0, 2]]).any()
    (mark,) = [line for line in ax.lines if line.get_marker() == "x"]
    assert list(mark.get_xdata()) == [200.0]
    assert len(ax.texts) == 0  # nothing ran there: the x says it, no "0/1"


def test_text_levels_and_no_failures(drawn, tmp_path):
    rows = summary_rows([(0.0, 100.0), (0.16, 100.0)], {(0.16, 100.0)})
    rows = rows.with_columns(
        pl.when(pl.col("protocol.delays_s") > 0)
        .then(pl.lit("delayed"))
        .otherwise(pl.lit("direct"))
        .alias("channel")
    )
    figures_sweep.sweep_figure(rows, "channel", METHODS, tmp_path / "f.png")
    (mark,) = [line for line in drawn[0].axes[0].lines if line.get_marker() == "x"]
    assert list(mark.get_xdata()) == [1.0]  # the second label's position
    clean = summary_rows([(0.0, 100.0), (0.0, 200.0)], set())
    figures_sweep.sweep_figure(clean, "coupling.k", METHODS, tmp_path / "g.png")
    ax = drawn[1].axes[0]
    assert not [line for line in ax.lines if line.get_marker() == "x"] and len(ax.texts) == 0
    assert drawn[1].get_figwidth() == pytest.approx(3.4)  # the legend stays inside
