"""The figures: box statistics, better/worse marks, density grid, paper-scale rendering."""

import time

import numpy as np
import polars as pl
import pytest
from PIL import Image

from dsest.reports.figures_ape import (
    ape_boxplot,
    box_stats,
    marks_from_tests,
    signed_error_boxplot,
)
from dsest.reports.figures_regression import (
    DENSITY_BLOCK,
    X_LIMIT_M,
    DensityGrid,
    Panel,
    force_limit,
    regression_figure,
    trial_xy,
)
from dsest.stats.compare import method_tests


def results_frame(conditions, seed=0):
    rng = np.random.default_rng(seed)
    rows = []
    for (axis, k0, delay), n in conditions.items():
        for r in range(n):
            for m, base in (("naive", 4 + 100 * delay), ("ols", 5.0), ("nwls", 3.0)):
                rows.append(
                    {
                        "trial_id": f"{axis}{k0}{delay}{r}",
                        "axis": axis,
                        "k0_nominal": k0,
                        "delay_s": delay,
                        "method": m,
                        "ape_pct": float(base * np.exp(rng.normal(0, 0.3))),
                    }
                )
    return pl.DataFrame(rows)


def test_box_stats_match_matplotlib():
    from matplotlib.cbook import boxplot_stats

    rng = np.random.default_rng(1)
    for n in (1, 2, 5, 10, 33):
        values = np.concatenate([rng.normal(size=n), [8.0]])  # one far outlier
        ours = box_stats(values)
        ref = boxplot_stats(values)[0]
        assert (ours.q1, ours.median, ours.q3) == pytest.approx((ref["q1"], ref["med"], ref["q3"]))
        assert (ours.low, ours.high) == pytest.approx((ref["whislo"], ref["whishi"]))


def test_boxplot_layout_stars_and_files(tmp_path):
    conditions = {(a, k, d): 10 for a in "xy" for k in (60.0, 120.0) for d in (0.0, 0.16, 0.32)}
    data = results_frame(conditions)
    tests = method_tests(data)
    png, pdf = tmp_path / "b.png", tmp_path / "b.pdf"
    info = ape_boxplot(data, tests.table, png, pdf, alpha=0.05, dpi=300)
    assert (info.nrows, info.ncols) == (2, 2)
    # every mark drawn is a significant X-vs-naive row, its direction the sign of the medians
    expected = sorted(
        (
            (
                r["axis"],
                r["k0_nominal"],
                r["delay_s"],
                r["method_a"],
                "better" if r["median_a"] < r["median_b"] else "worse",
            )
            for r in tests.table.iter_rows(named=True)
            if r["method_b"] == "naive" and r["p_value"] < 0.05
        ),
        key=str,
    )
    assert info.stars == expected and expected  # some significant, none invented
    assert {d for *_, d in info.stars} == {"better", "worse"}  # OLS worse at 0 ms here
    assert not any(m == "naive" for *_, m, _ in info.stars)
    # the panels of a row share their vertical scale
    assert info.ylims[("x", 60.0)] == info.ylims[("x", 120.0)]
    with Image.open(png) as img:  # 300 dpi at the single-column width of the paper
        # 300 dpi; matplotlib versions differ in rounding the last pixel
        expected = (info.size_in[0] * 300, info.size_in[1] * 300)
        assert all(abs(got - want) <= 1 for got, want in zip(img.size, expected, strict=True))
    assert info.size_in[0] == pytest.approx(3.4)
    assert pdf.read_bytes().startswith(b"%PDF") and pdf.stat().st_size < 5e6


def test_marks_follow_the_chosen_p_and_free_y(tmp_path):
    conditions = {("x", k, d): 10 for k in (60.0, 120.0) for d in (0.0, 0.32)}
    data = results_frame(conditions)
    table = method_tests(data).table
    unadjusted = marks_from_tests(table, 0.05, "none")
    holm = marks_from_tests(table, 0.05, "holm")
    assert set(holm) <= set(unadjusted)
    for key, direction in holm.items():
        assert unadjusted[key] == direction
    info = ape_boxplot(data, table, tmp_path / "b.png", None, p_adjust="holm", share_y=False)
    assert {tuple(k[:4]) for k in info.stars} == set(holm)
    assert info.ylims[("x", 60.0)] != info.ylims[("x", 120.0)]


def test_signed_error_figure_has_negative_values(tmp_path):
    data = results_frame({("y", 60.0, 0.32): 5}).with_columns(
        (pl.col("ape_pct") * pl.when(pl.col("method") == "naive").then(-1).otherwise(1)).alias(
            "signed_pct"
        )
    )
    info = signed_error_boxplot(data, tmp_path / "s.png", tmp_path / "s.pdf", dpi=60)
    low, high = info.ylims[("y", 60.0)]
    assert low < 0 < high and info.stars == []


def test_boxplot_single_condition_and_svg(tmp_path):
    data = results_frame({("y", 60.0, 0.08): 3})
    info = ape_boxplot(data, method_tests(data).table, tmp_path / "b.png", tmp_path / "b.svg")
    assert (info.nrows, info.ncols) == (1, 1)
    assert info.stars == []  # n = 3 vs 3 cannot reach p < 0.05
    assert b"<svg" in (tmp_path / "b.svg").read_bytes()[:500]


def test_boxplot_without_any_ape_raises(tmp_path):
    data = results_frame({("x", 60.0, 0.0): 2}).with_columns(
        pl.lit(None).cast(pl.Float64).alias("ape_pct")
    )
    with pytest.raises(ValueError):
        ape_boxplot(data, method_tests(data).table, tmp_path / "b.png", None)


def test_density_grid_counts_like_histogram2d():
    rng = np.random.default_rng(2)
    x, y = rng.normal(0, 0.015, 5000), rng.normal(0, 1.0, 5000)
    grid = DensityGrid((-0.02, 0.02), (-1.5, 1.5), nx=40, ny=30)
    grid.add(x[:2000], y[:2000])
    grid.add(x[2000:], y[2000:])
    ref, _, _ = np.histogram2d(y, x, bins=[30, 40], range=[[-1.5, 1.5], [-0.02, 0.02]])
    inside = (np.abs(x) < 0.02) & (np.abs(y) < 1.5)
    # histogram2d includes the right edge; no sample lands exactly on it here
    np.testing.assert_array_equal(grid.counts, ref.astype(np.int64))
    assert grid.total == 5000 and grid.outside == 5000 - inside.sum()


@pytest.mark.parametrize("spread", [0.003, 0.015])  # all inside the window, some outside
def test_density_grid_counts_like_histogram2d_over_many_blocks(spread):
    rng = np.random.default_rng(3)
    n = 3 * DENSITY_BLOCK + 17  # blocks, then a short one
    x, y = rng.normal(0, spread, n), rng.normal(0, spread * 50, n)
    x[[5, DENSITY_BLOCK + 1]] = np.nan  # never counted inside
    grid = DensityGrid((-0.02, 0.02), (-1.5, 1.5), nx=40, ny=30)
    grid.add(x, y)
    ref, _, _ = np.histogram2d(y, x, bins=[30, 40], range=[[-1.5, 1.5], [-0.02, 0.02]])
    np.testing.assert_array_equal(grid.counts, ref.astype(np.int64))
    assert grid.total == n and grid.outside == n - int(ref.sum())
    assert (grid.outside > 2) == (spread > 0.01)


def test_density_grid_origin_and_sign_count_what_trial_xy_gives():
    rng = np.random.default_rng(4)
    n = 2 * DENSITY_BLOCK + 5
    x2 = 0.003 + 0.012 * np.sin(np.arange(n) / 500) + rng.normal(0, 1e-4, n)
    f2 = rng.normal(0, 0.8, x2.size)
    direct = DensityGrid((-0.02, 0.02), (-1.5, 1.5), nx=40, ny=30)
    direct.add(x2, f2, x_origin=float(x2[0]), y_sign=-1.0)
    ref = DensityGrid((-0.02, 0.02), (-1.5, 1.5), nx=40, ny=30)
    ref.add(*trial_xy(x2, f2))
    np.testing.assert_array_equal(direct.counts, ref.counts)
    assert (direct.total, direct.outside) == (ref.total, ref.outside)
    assert direct.counts.sum() > 0.9 * n


def test_trial_xy_flips_the_novice_force():
    x2 = np.array([0.01, 0.02, 0.0])
    f2 = -60.0 * (x2 - x2[0])
    e, force = trial_xy(x2, f2)
    np.testing.assert_allclose(force, 60.0 * e)


def test_force_limit():
    assert force_limit([60.0, -130.0, None]) == pytest.approx(1.25 * 130 * X_LIMIT_M)
    assert force_limit([]) > 0


def test_regression_at_paper_scale_is_fast_and_small(tmp_path):
    """16 panels x 600 000 samples: renders in seconds, PDF well under 5 MB, ±0.02 m axis."""
    rng = np.random.default_rng(3)
    panels = []
    start = time.perf_counter()
    for axis in "xy":
        for k0 in (60.0, 120.0):
            ylim = force_limit([k0 * 1.1])
            for delay in (0.0, 0.08, 0.16, 0.32):
                grid = DensityGrid((-X_LIMIT_M, X_LIMIT_M), (-ylim, ylim))
                for _ in range(10):
                    t = np.arange(60_000) / 1000.0
                    e = 0.03 * np.sin(0.518 * t)
                    grid.add(e, k0 * e + rng.normal(0, 0.05, e.size))
                est = {
                    m: k0 * (1 + rng.normal(b, 0.02, 10))
                    for m, b in (("naive", -delay), ("ols", 0.01), ("nwls", 0.0))
                }
                panels.append(Panel(axis, k0, delay, grid, est, 10))
    accumulated = time.perf_counter() - start
    png, pdf = tmp_path / "r.png", tmp_path / "r.pdf"
    start = time.perf_counter()
    info = regression_figure(panels, png, pdf, dpi=300)
    rendered = time.perf_counter() - start
    assert (info.nrows, info.ncols) == (4, 4)
    assert info.size_in[0] == pytest.approx(7.0)
    assert all(xlim == pytest.approx((-0.02, 0.02)) for xlim, _ in info.limits.values())
    assert info.limits[("x", 60.0, 0.0)][1] == info.limits[("x", 60.0, 0.32)][1]  # shared row
    assert pdf.stat().st_size < 5e6
    assert accumulated < 10 and rendered < 15  # generous: shared 2-core machine


def test_regression_missing_combination_is_blank(tmp_path):
    grid = DensityGrid((-0.02, 0.02), (-2.0, 2.0))
    panels = [
        Panel("x", 60.0, 0.0, grid, {"naive": np.array([59.0, 61.0])}),
        Panel("y", 60.0, 0.32, grid, {"nwls": np.array([60.0])}),
    ]
    info = regression_figure(panels, tmp_path / "r.png", None)
    assert (info.nrows, info.ncols) == (2, 2) and len(info.limits) == 2


def test_the_interval_level_is_named_from_the_results():
    from dsest.reports.style import ci_label

    assert ci_label([0.95, 0.95, None]) == "95 %"
    assert ci_label([0.9]) == "90 %"
    assert ci_label([0.9, 0.95]) == "per-trial level"
    assert ci_label([None]) == ""


def test_legend_row_is_one_frameless_row_at_the_height_asked():
    from matplotlib.lines import Line2D

    from dsest.reports import style

    fig = style.new_figure(3.0, 2.0)
    handles = [Line2D([], [], label=name) for name in ("a", "b", "c")]
    style.legend_row(fig, handles)
    style.legend_row(fig, handles[:2], ncol=1, y=0.0, loc="lower center", handlelength=0.5)
    top, bottom = fig.legends
    assert [t.get_text() for t in top.get_texts()] == ["a", "b", "c"]
    assert (top._ncols, bottom._ncols) == (3, 1)
    assert (top._loc, bottom._loc) == (9, 8)  # upper center, lower center
    assert not top.get_frame_on() and not bottom.get_frame_on()
    assert bottom.handlelength == 0.5
    width, height = fig.get_figwidth() * fig.dpi, fig.get_figheight() * fig.dpi
    assert tuple(top.get_bbox_to_anchor().bounds[:2]) == (width / 2, height)
    assert tuple(bottom.get_bbox_to_anchor().bounds[:2]) == (width / 2, 0.0)
