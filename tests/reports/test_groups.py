"""The group comparison of a report split by partition keys (reports.groups), on small
hand-made frames."""

import numpy as np
import polars as pl
import pytest
from scipy import stats as sps

from dsest.reports import groups


def frame(per_group, observers=(None,)):
    """One row per trial x method (nwls only), APE given per group."""
    rows = []
    for subject, apes in per_group.items():
        for i, ape in enumerate(apes):
            for obs in observers:
                rows.append(
                    {
                        "subject": subject,
                        "trial_id": f"{subject}/t{i}-{obs}",
                        "axis": "x",
                        "k0_nominal": 60.0,
                        "delay_s": 0.08,
                        "method": "nwls",
                        "observer": obs,
                        "ape_pct": ape,
                    }
                )
    return pl.DataFrame(rows)


def test_kruskal_wallis_for_three_groups_rank_sum_for_two():
    data = {"S01": [1.0, 2.0, 3.0, 4.0], "S02": [5.0, 6.0, 7.0], "S03": [2.5, 3.5, 9.0]}
    f = frame(data)
    gs = groups.groups_of(f, ["subject"])
    assert [g.label for g in gs] == ["subject=S01", "subject=S02", "subject=S03"]
    row = groups.comparison(f, ["subject"], gs).row(0, named=True)
    h = sps.kruskal(*data.values())
    assert row["test"] == "kruskal-wallis" and row["groups_tested"] == 3
    assert row["statistic"] == pytest.approx(h.statistic)
    assert row["p_value"] == pytest.approx(h.pvalue)
    assert row["ape_median[subject=S02]"] == 6.0 and row["n[subject=S01]"] == 4
    two = {k: data[k] for k in ("S01", "S02")}
    f2 = frame(two)
    row = groups.comparison(f2, ["subject"], groups.groups_of(f2, ["subject"])).row(0, named=True)
    u = sps.mannwhitneyu(*two.values(), alternative="two-sided")
    assert row["test"] == "rank-sum" and row["p_value"] == pytest.approx(u.pvalue)


def test_no_test_with_fewer_than_two_groups_of_two_trials():
    f = frame({"S01": [1.0, 2.0], "S02": [3.0]})
    row = groups.comparison(f, ["subject"], groups.groups_of(f, ["subject"])).row(0, named=True)
    assert row["groups_tested"] == 1 and row["test"] is None and row["p_value"] is None
    assert row["n[subject=S02]"] == 1 and row["ape_median[subject=S02]"] == 3.0


def test_observers_are_never_pooled():
    f = frame({"S01": [1.0, 2.0, 3.0], "S02": [4.0, 5.0, 6.0]}, observers=("echo", "shift"))
    table = groups.comparison(f, ["subject"], groups.groups_of(f, ["subject"]))
    assert table["observer"].to_list() == ["echo", "shift"]
    assert table["n[subject=S01]"].to_list() == [3, 3]  # not 6: a trial counted once


def test_folder_names_are_hive_and_quoted():
    f = pl.DataFrame({"site": ["a/b", None], "x": [1, 2]})
    gs = groups.groups_of(f, ["site"])
    assert [g.path for g in gs] == ["site=a%2Fb", "site=__HIVE_DEFAULT_PARTITION__"]
    assert np.array_equal(f.filter(groups.in_group(["site"], gs[1]))["x"].to_numpy(), [2])


def test_observer_pairs_stay_within_a_partition():
    """Without an observer suffix, a simulated trial is its condition and repeat: read
    from a dataset, its partition too (repeat 0 of two sessions is two trials)."""
    from dsest.dataset import LOCAL_ID
    from dsest.reports.observers import pair_ids

    f = pl.DataFrame(
        {
            "trial_id": ["s=1/a", "s=2/a", "s=1/b-echo"],
            LOCAL_ID: ["a", "a", "b-echo"],
            "observer": ["echo"] * 3,
            "axis": ["x"] * 3,
            "k0_nominal": [60.0] * 3,
            "delay_s": [0.0] * 3,
            "repeat": [0, 0, 0],
        }
    )
    ids = f.select(pair_ids(f))["trial_id"].to_list()
    assert ids[0] != ids[1] and ids[2] == "s=1/b"


def test_the_group_figure_scale_holds_every_panels_points(tmp_path, monkeypatch):
    """The panels of a row share one scale, which must reach the largest median of any of
    them (a limit set while the row was drawn hid OLS and NWLS above naive's)."""
    import polars as pl

    from dsest.reports import figures_groups

    drawn = []
    monkeypatch.setattr(
        figures_groups.style, "save", lambda fig, png, vector, dpi: drawn.append(fig)
    )
    table = pl.DataFrame(
        {
            "axis": ["x"] * 3,
            "k0_nominal": [120.0] * 3,
            "delay_s": [0.16] * 3,
            "method": ["naive", "ols", "nwls"],
            "ape_median[a]": [0.03, 4.6, 3.4],
            "ape_median[b]": [0.05, 4.5, 3.3],
        }
    )
    figures_groups.group_figure(table, ["a", "b"], tmp_path / "g.png", None, dpi=50)
    (fig,) = drawn
    for ax in fig.axes:
        low, high = ax.get_ylim()
        assert low == 0
        for line in ax.lines:
            assert (line.get_ydata() <= high).all()
    assert fig.axes[0].get_ylim()[1] >= 4.6


def test_two_groups_use_the_reports_rank_sum_rule():
    """Two groups are compared by the report's rank-sum test (exact below 50 trials without
    ties, as R): 10 vs 12 trials, where scipy's own default would go asymptotic."""
    from dsest.stats.ranktests import rank_sum

    rng = np.random.default_rng(3)
    data = {"S01": list(rng.normal(5, 1, 10)), "S02": list(rng.normal(6, 1, 12))}
    f = frame(data)
    row = groups.comparison(f, ["subject"], groups.groups_of(f, ["subject"])).row(0, named=True)
    exact = sps.mannwhitneyu(data["S01"], data["S02"], alternative="two-sided", method="exact")
    assert row["p_value"] == pytest.approx(exact.pvalue, rel=1e-12)
    assert row["p_value"] == rank_sum(data["S01"], data["S02"]).p_value
