"""CSV precision, Markdown, and the self-contained HTML page."""

import base64
import re

import polars as pl
import pytest

from dsest.reports import html, tables
from dsest.reports.claims import Claim


def test_csv_round_trips_floats_exactly(tmp_path):
    frame = pl.DataFrame(
        {"p_value": [0.1 + 0.2, 1.082508822446903e-05, None], "axis": ["x", "y", "x"]}
    )
    tables.write_csv(frame, tmp_path / "t.csv")
    text = (tmp_path / "t.csv").read_text()
    assert text.splitlines()[0] == "p_value,axis"
    back = pl.read_csv(tmp_path / "t.csv")
    assert back["p_value"].to_list() == frame["p_value"].to_list()
    assert text.splitlines()[3] == ",x"  # a missing value is an empty field


@pytest.mark.parametrize(
    "p,text", [(None, "–"), (0.5, "0.50"), (0.0312, "0.0312"), (1.2e-5, "1.20e-05")]
)
def test_fmt_p(p, text):
    assert tables.fmt_p(p) == text


@pytest.mark.parametrize(
    ("p", "text"), [(0.01, "**0.01**"), (0.05, "0.05"), (0.2, "0.20"), (None, "–")]
)
def test_p_cell_is_bold_below_alpha_only(p, text):
    assert tables.p_cell(p, 0.05) == text


def test_md_table_escapes_pipes():
    out = tables.md_table(["a", "b"], [["1|2", "x"]])
    assert out.splitlines() == ["| a | b |", "|---|---|", "| 1\\|2 | x |"]


def test_html_is_self_contained_and_escaped():
    png = b"\x89PNG\r\n\x1a\nfake"
    claim = Claim("C1", "Naive <degrades>", "a < b", "supported", "text & more")
    page = html.render(
        title="dsest report",
        context="ctx <b>",
        claims=[claim],
        figures=[html.FigureBlock(title="APE", png=png, caption="cap", files=["a.png"])],
        skipped_figures=["Regression figure skipped"],
        tables=[html.TableBlock("T", "intro", ["h1", "h2"], [["**0.01**", "<x>"]], "t.csv")],
        notes=["a note"],
        provenance=html.provenance_html(
            [
                (
                    "Results",
                    "r.parquet",
                    {
                        "schema": "results",
                        "schema_version": 1,
                        "dsest_version": "0.1.0",
                        "steps": [
                            {
                                "step": "estimate",
                                "command": "dsest e",
                                "config": {"eps_m": 1e-4},
                                "inputs": [{"path": "t.parquet", "sha256": "ab" * 32}],
                            }
                        ],
                    },
                ),
                ("Samples", "s.parquet", None),
            ],
            {
                "step": "report",
                "command": "dsest report r.parquet",
                "config": {"alpha": 0.05},
                "inputs": [],
            },
        ),
        version="0.1.0",
    )
    assert page.startswith("<!DOCTYPE html>")
    assert not re.search(r"""(src|href)=["']?(https?:)?//""", page)  # nothing fetched
    assert "<script" not in page
    data = re.search(r'src="data:image/png;base64,([^"]+)"', page).group(1)
    assert base64.b64decode(data) == png
    assert "Naive &lt;degrades&gt;" in page and "ctx &lt;b&gt;" in page
    assert "<strong>0.01</strong>" in page and "&lt;x&gt;" in page
    assert "ab" * 32 in page and "dsest e" in page and "carries no dsest provenance" in page
    assert "Regression figure skipped" in page and "a note" in page
    assert "Rule: a &lt; b" in page and 'id="claim-c1"' in page
    toc = page.split('<nav class="toc">')[1].split("</nav>")[0]
    for anchor in ("claims", "figures", "tables", "notes", "provenance"):
        assert f'href="#{anchor}"' in toc and f'id="{anchor}"' in page
