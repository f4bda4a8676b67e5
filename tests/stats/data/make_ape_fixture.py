"""Generate ape_fixture.csv: synthetic per-trial APE (%) for the R reference values.

Run once (python tests/stats/data/make_ape_fixture.py), then
Rscript tests/stats/data/wilcox_reference.R. Both outputs are committed, so the
tests need neither R nor this script. The design is the paper's (2 axes x 2 k0 x
4 delays x 10 repeats x 3 methods) with, on purpose:

* Y axis, K0 = 120, 80 ms: values rounded to 1 % (ties: normal approximation);
* X axis, K0 = 120, 160 ms: repeats 7-9 missing (unequal group sizes);
* Y axis, K0 = 60, 320 ms: a single trial (no test; R's table has no row);
* X axis, K0 = 60, 0 ms, nwls: one null APE (a degenerate fit).
"""

from pathlib import Path

import numpy as np

HERE = Path(__file__).parent


def main() -> None:
    rng = np.random.default_rng(20240611)
    lines = ["trial_id,axis,k0_nominal,delay_s,repeat,method,ape_pct"]
    for axis in ("x", "y"):
        for k0 in (60.0, 120.0):
            for delay in (0.0, 0.08, 0.16, 0.32):
                repeats = range(10)
                if (axis, k0, delay) == ("x", 120.0, 0.16):
                    repeats = range(7)
                if (axis, k0, delay) == ("y", 60.0, 0.32):
                    repeats = range(1)
                for r in repeats:
                    tid = f"{axis}-k{k0:03.0f}-d{delay * 1000:03.0f}-r{r:02d}"
                    for method, median in (
                        ("naive", 4 + 120 * delay),
                        ("ols", 5 + 10 * delay),
                        ("nwls", 3 + 5 * delay),
                    ):
                        ape = median * float(np.exp(rng.normal(0, 0.35)))
                        if (axis, k0, delay) == ("y", 120.0, 0.08):
                            ape = float(np.round(ape))
                        text = f"{ape:.17g}"
                        if (axis, k0, delay, method, r) == ("x", 60.0, 0.0, "nwls", 3):
                            text = "NA"
                        lines.append(f"{tid},{axis},{k0:g},{delay:g},{r},{method},{text}")
    (HERE / "ape_fixture.csv").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
