"""Figures of the velocity dependence: the bins' summary over repeats against a hand count,
and both figures drawn from small frames (PNG of the expected size, vector copy)."""

import struct

import numpy as np
import polars as pl
import pytest

from dsest.reports import figures_velocity as fv
from dsest.reports import style
from dsest.reports import velocity_claims as vc


def _bins():
    rows = []
    for limb in (vc.REFLEX_OFF, vc.REFLEX_ON):
        for delay in (0.0, 0.08):
            for rep in range(4):
                for method in ("nwls", "reference"):
                    for b in range(3):
                        s = 0.01 * (b + 1) + 0.001 * rep
                        k = 200.0 + (300.0 if limb == vc.REFLEX_ON else 40.0) * s + rep
                        rows.append(
                            {
                                "trial_id": f"x-{limb}-ramps-{delay}-{rep}",
                                "axis": "x",
                                "limb": limb,
                                "profile": "ramps",
                                "delay_s": delay,
                                "repeat": rep,
                                "method": method,
                                "bin": b,
                                "s_median_m_s": s,
                                "k_hat": None if rep == 3 and b == 2 else k,
                            }
                        )
    return pl.DataFrame(rows, schema={k: vc.BIN_TYPES[k] for k in rows[0]})


def _png_size(path):
    head = path.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", head[16:24])


def test_bins_summary_medians_and_quartiles_over_repeats():
    summary = fv.bins_summary(_bins())
    assert list(summary.columns) == list(fv.BINS_SUMMARY_TYPES)
    assert summary.height == 2 * 2 * 2 * 3
    r = summary.filter(
        (pl.col("limb") == vc.REFLEX_ON)
        & (pl.col("delay_s") == 0.0)
        & (pl.col("method") == "nwls")
        & (pl.col("bin") == 0)
    ).row(0, named=True)
    s = np.array([0.010, 0.011, 0.012, 0.013])
    k = 200.0 + 300.0 * s + np.arange(4)
    assert r["n_trials"] == 4
    assert r["s_median_m_s"] == pytest.approx(np.median(s))
    assert r["k_median"] == pytest.approx(np.median(k))
    assert (r["k_q1"], r["k_q3"]) == pytest.approx(tuple(np.quantile(k, [0.25, 0.75])))
    last = summary.filter(pl.col("bin") == 2).row(0, named=True)
    assert last["n_trials"] == 3  # the null k_hat of repeat 3 is left out
    assert summary["method"].to_list()[:6] == ["nwls"] * 3 + ["reference"] * 3
    assert (
        fv.bins_summary(_bins().with_columns(pl.lit(None, pl.Float64).alias("k_hat"))).height == 0
    )


def test_resistance_figure_draws_png_and_vector(tmp_path):
    png, pdf = tmp_path / "r.png", tmp_path / "r.pdf"
    fv.resistance_figure(fv.bins_summary(_bins()), png, pdf, 100)
    width, height = _png_size(png)
    assert width == 700 and height == round((0.6 + 1.75) * 100)  # one profile row
    assert pdf.read_bytes()[:5] == b"%PDF-"


def test_index_figure_draws_one_panel_per_profile_and_method(tmp_path):
    rows = []
    for profile in ("ramps", "sine"):
        for limb in (vc.REFLEX_OFF, vc.REFLEX_ON):
            for rep in range(3):
                for method in ("naive", "nwls", "reference"):
                    v = (0.15 if limb == vc.REFLEX_ON and profile == "ramps" else 0.0) + 0.01 * rep
                    rows.append(
                        {
                            "trial_id": f"{profile}-{limb}-{rep}",
                            "axis": "x",
                            "limb": limb,
                            "profile": profile,
                            "delay_s": 0.16,
                            "repeat": rep,
                            "method": method,
                            "vdi": v,
                            "vdi_ci_low": None if rep == 0 else v - 0.02,
                            "vdi_ci_high": None if rep == 0 else v + 0.02,
                        }
                    )
    index = pl.DataFrame(rows, schema={k: vc.INDEX_TYPES[k] for k in rows[0]})
    png, svg = tmp_path / "i.png", tmp_path / "i.svg"
    fv.index_figure(index, png, svg, 100)
    assert _png_size(png) == (700, round((0.75 + 1.6 * 2) * 100))
    assert b"<svg" in svg.read_bytes()[:400]


def test_labels_and_colours_of_the_reference():
    assert style.method_label("reference") == "Reference"
    assert style.method_label("nwls") == "NWLS"
    assert style.method_colour("reference") == style.REFERENCE_COLOUR
    assert style.method_colour("naive") != style.method_colour("ols")
