"""``dsest.sweep`` and ``dsest.plan`` refuse absurd sizes at once (they hung before), with
the command line's ConfigError naming the keyword; each call runs in a child with 3 GiB
of address space and 30 s, so a missing guard fails the test instead of the machine."""

import sys
import textwrap

import pytest

from tests.bounded import bounded_run

CASES = {
    "plan_range": (
        "dsest.plan(k_from=60, k_to=72, out_dir=OUT, repeats=range(2, 10**9 + 1))",
        "repeats",
        "1,000,000,000 repeats = 400,000,000,000 trials",
    ),
    "plan_list": (
        "dsest.plan(k_from=60, k_to=72, out_dir=OUT, repeats=[2, 10**9])",
        "repeats",
        "1,000,000,000 repeats = 400,000,000,000 trials",
    ),
    "plan_experiments": (
        "dsest.plan(k_from=60, k_to=72, out_dir=OUT, experiments=10**9)",
        "experiments",
        "1,000,000,000 experiments x 20 repeats",
    ),
    "sweep_sample": (
        "dsest.sweep({'base': {'duration_s': 2.0, 'sample_rate_hz': 100.0}, "
        "'sample': {'n': 10**12, 'ranges': {'noise.force_sd': [0.0, 0.5]}}}, "
        "out_dir=OUT)",
        "grid",
        "[sample] n: 1,000,000,000,000 configurations",
    ),
    "sweep_grid": (
        "dsest.sweep({'base': {'duration_s': 2.0, 'sample_rate_hz': 100.0}, "
        "'grid': {'seed': list(range(100_000)), 'noise.force_sd': "
        "[0.01 * i for i in range(1, 1001)]}}, out_dir=OUT)",
        "grid",
        "[grid]: 100,000,000 configurations (100,000 x 1,000 levels)",
    ),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_the_api_refuses_absurd_sizes_at_once(tmp_path, case):
    call, key, text = CASES[case]
    code = textwrap.dedent(f"""
        import time
        import dsest
        from dsest.errors import ConfigError
        # the jobs' imports (scipy.stats: 1-2 s on a loaded machine) are not the refusal
        import dsest.jobs.plan, dsest.jobs.sweep
        OUT = {str(tmp_path / "out")!r}
        start = time.monotonic()
        try:
            {call}
        except ConfigError as exc:
            print(exc.key, round(time.monotonic() - start, 3), exc.problem, sep="\\n")
    """)
    done = bounded_run([sys.executable, "-c", code])
    assert done.returncode == 0, (done.returncode, done.stderr[-500:])
    got_key, seconds, problem = done.stdout.splitlines()
    assert got_key == key and text in problem and "at most about" in problem
    assert float(seconds) < 2.0
    assert list(tmp_path.iterdir()) == []
