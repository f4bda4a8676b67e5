"""Generate synth_ape.csv: the per-trial APE of the simulator's paper protocol.

Run once from the repository root (python tests/stats/data/make_synth_fixture.py
[RESULTS]), then ``Rscript tests/stats/data/wilcox_reference.R synth_ape.csv r_synth_``.
Without RESULTS it runs ``dsest ingest synth`` (paper protocol, seed 0) and
``dsest estimate`` in a temporary folder. The committed CSV keeps the numbers
the R reference was computed from, so the test does not depend on later
changes to the simulator's preset.
"""

import subprocess
import sys
import tempfile
from pathlib import Path

import polars as pl

HERE = Path(__file__).parent


def main() -> None:
    if len(sys.argv) > 1:
        results = Path(sys.argv[1])
    else:
        tmp = Path(tempfile.mkdtemp())
        subprocess.run(
            ["dsest", "ingest", "synth", "--seed", "0", "-o", str(tmp / "t.parquet"), "-q"],
            check=True,
        )
        subprocess.run(
            ["dsest", "estimate", str(tmp / "t.parquet"), "-o", str(tmp / "r.parquet"), "-q"],
            check=True,
        )
        results = tmp / "r.parquet"
    frame = pl.read_parquet(results).select(
        "trial_id", "axis", "k0_nominal", "delay_s", "repeat", "method", "ape_pct"
    )
    lines = ["trial_id,axis,k0_nominal,delay_s,repeat,method,ape_pct"]
    for r in frame.iter_rows(named=True):
        ape = "NA" if r["ape_pct"] is None else f"{r['ape_pct']:.17g}"
        lines.append(
            f"{r['trial_id']},{r['axis']},{r['k0_nominal']:g},{r['delay_s']:g},"
            f"{r['repeat']},{r['method']},{ape}"
        )
    (HERE / "synth_ape.csv").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
