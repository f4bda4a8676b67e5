"""``dsest.jobs.sweep``: grid files, configurations and their hashes, one configuration against
``dsest ingest synth`` + ``dsest estimate`` on the same protocol, incremental runs (rerun,
an extended grid, --force, chunk sizes), failed configurations, the summary by brute force."""

import numpy as np
import polars as pl
import pytest

from dsest.errors import ConfigError
from dsest.ingest.synth import config as synth_config
from dsest.jobs.context import JobContext
from dsest.jobs.estimate import EstimateConfig, estimate_file
from dsest.jobs.sweep import (
    PARTS,
    RESULTS,
    auto_chunk,
    configurations,
    evaluate,
    existing_parts,
    parse_grid,
    resolved_base,
    sweep,
)
from dsest.jobs.synth import synth_file
from dsest.stats.sweep_summary import marginal_summary

#: Short trials: 3 s at 100 Hz, one condition, 2 repeats (about 60 ms per configuration).
BASE = {
    "duration_s": 3.0,
    "sample_rate_hz": 100.0,
    "protocol": {"axes": ["x"], "k0": [60.0], "delays_s": [0.16], "repeats": 2},
}


def grid(**tables):
    return {"base": BASE, **tables}


def test_grid_linked_and_sample_give_the_product_of_their_levels():
    spec = parse_grid(
        grid(
            grid={"axis": {"x": {"coulomb1": [0.0, 0.1, 0.3]}}, "noise.force_sd": [0.05, 0.3]},
            linked=[{"axis.x.m1": [1.5, 3.0], "axis.x.b1": [20.0, 26.7]}],
            sample={
                "n": 4,
                "seed": 3,
                "ranges": {
                    "noise.k0_spread": [0.0, 0.1],
                    "axis.x.coulomb2": {"log": [0.01, 0.3]},
                    "protocol.delays_s": {"choice": [0.08, 0.32]},
                },
            },
        )
    )
    assert spec.keys == (
        "axis.x.coulomb1",
        "noise.force_sd",
        "axis.x.m1",
        "axis.x.b1",
        "noise.k0_spread",
        "axis.x.coulomb2",
        "protocol.delays_s",
    )
    assert spec.size == 3 * 2 * 2 * 4
    configs = configurations(spec)
    assert len(configs) == 48 and len({c.digest for c in configs}) == 48
    first, last = configs[0].config, configs[-1].config
    assert first.axis["x"].coulomb1 == 0.0 and last.axis["x"].coulomb1 == 0.3
    # linked keys move together, element by element
    assert {(c.config.axis["x"].m1, c.config.axis["x"].b1) for c in configs} == {
        (1.5, 20.0),
        (3.0, 26.7),
    }
    # the untouched keys are the base's (over the H-MAN preset)
    assert all(c.config.axis["y"] == resolved_base(BASE).axis["y"] for c in configs)
    drawn = [c.config.noise.k0_spread for c in configs[:4]]
    assert all(0.0 <= v <= 0.1 for v in drawn) and len(set(drawn)) == 4
    assert all(0.01 <= c.config.axis["x"].coulomb2 <= 0.3 for c in configs)
    assert {c.config.protocol.delays_s for c in configs} <= {(0.08,), (0.32,)}


def test_sample_draws_are_reproducible_and_stable_when_n_or_keys_grow():
    def draws(n, ranges):
        spec = parse_grid(grid(sample={"n": n, "seed": 7, "ranges": ranges}))
        return [c.config.noise.force_sd for c in configurations(spec)]

    small = draws(5, {"noise.force_sd": [0.0, 0.5]})
    assert small == draws(5, {"noise.force_sd": [0.0, 0.5]})
    assert draws(8, {"noise.force_sd": [0.0, 0.5]})[:5] == small
    assert draws(5, {"noise.force_sd": [0.0, 0.5], "axis.x.coulomb1": [0.0, 0.1]}) == small
    # with numpy directly: uniform on [low, high) from the key's own stream
    assert all(0.0 <= v < 0.5 for v in small)


@pytest.mark.parametrize(
    "tables, message",
    [
        (grid(grid={"axis.x.m9": [1.0]}), "axis.x.m9"),
        (grid(grid={"axis.x.m1": [1.5, -1.0]}), "must be > 0 kg"),
        (grid(grid={"axis.x.m1": 1.5}), "non-empty list of levels"),
        (grid(grid={"axis.x.m1": [1.5, 1.5]}), "repeated levels"),
        (grid(linked=[{"axis.x.m1": [1.5, 3.0], "axis.x.b1": [20.0]}]), "equal lengths"),
        (grid(grid={"axis.x.m1": [1.5]}, linked=[{"axis.x.m1": [2.0]}]), "swept twice"),
        (grid(sample={"n": 3, "ranges": {"noise.force_sd": [0.5, 0.1]}}), "low < high"),
        (grid(sample={"n": 0, "ranges": {"noise.force_sd": [0.0, 0.1]}}), "n: must be"),
        (grid(), "no key to sweep"),
        ({"base": BASE, "grids": {}}, "unknown table"),
        (grid(grid={"noise.force_sd": [0.1]}, estimate={"methods": ["lsq"]}), "unknown method"),
        ({"base": {"duration_s": -1.0}, "grid": {"noise.force_sd": [0.1]}}, "duration_s"),
    ],
)
def test_bad_grids_name_the_key_before_any_work(tables, message):
    with pytest.raises(ConfigError) as err:
        parse_grid(tables, "g.toml")
    assert err.value.key == "grid" and message in str(err.value)
    assert str(err.value).startswith("grid: g.toml: ")


def test_hash_changes_with_the_configuration_and_the_estimator_options():
    spec = parse_grid(grid(grid={"noise.force_sd": [0.05, 0.3]}))
    other = parse_grid(grid(grid={"noise.force_sd": [0.05, 0.3]}, estimate={"methods": ["nwls"]}))
    a, b = configurations(spec), configurations(other)
    assert a[0].digest != a[1].digest and a[0].digest != b[0].digest
    assert [c.digest for c in configurations(spec)] == [c.digest for c in a]


def test_one_configuration_equals_ingest_synth_then_estimate(tmp_path):
    """evaluate() on a configuration = condition_summary of ``dsest estimate``'s results on
    the trials file ``dsest ingest synth`` writes for it (medians re-done with numpy)."""
    config = synth_config.validate(
        synth_config.merge(
            resolved_base(BASE), {"protocol": {"delays_s": [0.0, 0.16], "repeats": 3}}
        )
    )
    estimate = EstimateConfig(ci_level=None)
    rows, trials = evaluate(config, estimate)
    assert trials == 6 and rows.height == 2 * 3
    synth_file(config, tmp_path / "t.parquet", JobContext("test"))
    estimate_file(tmp_path / "t.parquet", tmp_path / "r.parquet", estimate, JobContext("test"))
    results = pl.read_parquet(tmp_path / "r.parquet")
    for r in rows.iter_rows(named=True):
        mine = results.filter(
            (pl.col("delay_s") == r["delay_s"]) & (pl.col("method") == r["method"])
        )
        ape = mine["ape_pct"].to_numpy()
        signed = ((mine["k_hat"] - mine["k_ref"]) / mine["k_ref"].abs() * 100).to_numpy()
        assert r["n"] == 3
        assert r["ape_median"] == pytest.approx(np.median(ape), rel=1e-12)
        assert r["ape_q1"] == pytest.approx(np.quantile(ape, 0.25), rel=1e-12)
        assert r["signed_median"] == pytest.approx(np.median(signed), rel=1e-12)
        assert r["mean_k_hat"] == pytest.approx(mine["k_hat"].mean(), rel=1e-12)


def _results(out):
    return pl.read_parquet(out / RESULTS).sort("config", "method")


def test_reruns_do_only_what_is_missing_and_any_chunking_gives_the_same_results(tmp_path):
    levels = [0.0, 0.05, 0.1, 0.2]
    spec = parse_grid(grid(grid={"axis.x.coulomb1": levels, "noise.force_sd": [0.05, 0.3]}))
    out = tmp_path / "sweep"
    first = sweep(spec, out, JobContext("test"), chunk=3)
    assert (first.configurations, first.computed, first.skipped, first.tasks) == (8, 8, 0, 3)
    results = _results(out)
    assert results.height == 8 * 3 and set(results["status"]) == {"ok"}
    assert len(existing_parts(out / PARTS)) == 3
    assert {"summary.csv", "summary.md", "ape_axis.x.coulomb1.png", "ape_noise.force_sd.png"} <= {
        p.name for p in out.iterdir()
    }
    again = sweep(spec, out, JobContext("test"))
    assert (again.computed, again.skipped, again.tasks) == (0, 8, 0)
    assert _results(out).equals(results)
    # one level more: only its configurations are computed; the old ones are kept
    wider = parse_grid(
        grid(grid={"axis.x.coulomb1": [*levels, 0.3], "noise.force_sd": [0.05, 0.3]})
    )
    grown = sweep(wider, out, JobContext("test"))
    assert (grown.computed, grown.skipped) == (2, 8)
    grown_results = _results(out)
    assert grown_results.height == 10 * 3
    old = grown_results.filter(pl.col("axis.x.coulomb1") != 0.3).drop("config")
    assert old.sort("config_hash", "method").equals(
        results.drop("config").sort("config_hash", "method")
    )
    # every configuration alone in its task, on two local processes: the same numbers
    from dsest.engine import EngineSpec

    single = sweep(spec, tmp_path / "single", JobContext("test"), EngineSpec(jobs=2), chunk=1)
    assert single.tasks == 8
    assert _results(tmp_path / "single").equals(results)
    forced = sweep(spec, out, JobContext("test"), force=True)
    assert (forced.computed, forced.skipped) == (8, 0)
    assert _results(out).equals(results)
    # --force replaced the parts of this sweep's configurations, kept the wider grid's extra
    assert len(existing_parts(out / PARTS)) == forced.tasks + grown.tasks
    held = {d for ds in existing_parts(out / PARTS).values() for d in ds}
    assert {c.digest for c in configurations(spec)} <= held


def test_a_failed_configuration_is_recorded_and_the_sweep_goes_on(tmp_path):
    # With no damping the delayed dyad is unstable at 160 ms: the simulator refuses it.
    spec = parse_grid(grid(linked=[{"axis.x.b1": [20.0, 0.0], "axis.x.b2": [20.0, 0.0]}]))
    messages = []
    summary = sweep(spec, tmp_path / "s", JobContext("test", warn=messages.append))
    assert summary.failed == 1 and summary.computed == 2
    results = _results(tmp_path / "s")
    failed = results.filter(pl.col("status") == "failed")
    assert failed.height == 1 and failed["axis.x.b1"][0] == 0.0
    assert "unstable" in failed["error"][0]
    assert results.filter(pl.col("status") == "ok").height == 3
    assert any("1 of 2 configurations failed" in m for m in messages)
    # a failed configuration is a result: it is not computed again
    assert sweep(spec, tmp_path / "s", JobContext("test")).computed == 0


def test_marginal_summary_against_numpy():
    rng = np.random.default_rng(0)
    a, b = np.repeat([0.0, 0.1, 0.3], 4), np.tile([1.0, 2.0], 6)
    rows = pl.DataFrame(
        {
            "config": np.arange(12),
            "a": a,
            "b": b,
            "method": ["ols"] * 12,
            "ape_median": rng.uniform(0, 50, 12),
            "signed_median": rng.normal(0, 10, 12),
        }
    )
    table = marginal_summary(rows, ["a", "b"])
    for key, values in (("a", a), ("b", b)):
        for level in np.unique(values):
            r = table.filter((pl.col("parameter") == key) & (pl.col("level_low") == level))
            chosen = rows["ape_median"].to_numpy()[values == level]
            assert r["configurations"][0] == chosen.size
            assert r["ape_median"][0] == pytest.approx(np.median(chosen))
            assert r["ape_q3"][0] == pytest.approx(np.quantile(chosen, 0.75))
            signed = rows["signed_median"].to_numpy()[values == level]
            assert r["signed_median"][0] == pytest.approx(np.median(signed))
    # a sampled key: 10 bins of about equal counts, every configuration in one
    many = pl.DataFrame(
        {
            "config": np.arange(100),
            "s": rng.uniform(0, 1, 100),
            "method": ["ols"] * 100,
            "ape_median": rng.uniform(0, 50, 100),
            "signed_median": np.zeros(100),
        }
    )
    binned = marginal_summary(many, ["s"])
    assert binned.height == 10 and binned["configurations"].sum() == 100
    assert binned["configurations"].min() >= 9


def test_auto_chunk_aims_at_a_second_per_task_and_keeps_workers_busy():
    spec = parse_grid(grid(grid={"noise.force_sd": [round(0.01 * i, 2) for i in range(1, 41)]}))
    todo = configurations(spec)
    estimate = spec.estimate
    one = auto_chunk(todo, estimate, workers=1)
    assert 1 <= one <= 10  # 40 configurations: at least 4 tasks
    assert auto_chunk(todo, estimate, workers=10) == 1


def test_a_named_linked_group_is_summarised_by_its_labels(tmp_path):
    spec = parse_grid(
        grid(
            grid={"noise.force_sd": [0.05, 0.3]},
            linked=[
                {
                    "name": "plant",
                    "labels": ["light", "heavy"],
                    "axis.x.m1": [1.0, 3.0],
                    "axis.x.m2": [1.0, 3.0],
                    "axis.x.b1": [20.0, 26.7],
                }
            ],
        )
    )
    assert spec.summary_keys == ("noise.force_sd", "plant")
    assert [spec.labels(i)["plant"] for i in range(4)] == ["light", "heavy", "light", "heavy"]
    sweep(spec, tmp_path / "s", JobContext("test"))
    results = _results(tmp_path / "s")
    assert set(zip(results["plant"], results["axis.x.m1"], strict=True)) == {
        ("light", 1.0),
        ("heavy", 3.0),
    }
    summary = pl.read_csv(tmp_path / "s" / "summary.csv")
    assert summary.filter(pl.col("parameter") == "plant")["level"].unique(
        maintain_order=True
    ).to_list() == ["light", "heavy"]
    assert (tmp_path / "s" / "ape_plant.png").exists()
    assert not (tmp_path / "s" / "ape_axis.x.m1.png").exists()
    for bad, message in (
        ({"name": "plant"}, "labels"),
        ({"name": "method", "labels": ["a", "b"]}, "column name"),
        ({"name": "plant", "labels": ["a"]}, "needs 2 distinct texts"),
    ):
        with pytest.raises(ConfigError, match=message):
            parse_grid(grid(linked=[{**bad, "axis.x.m1": [1.0, 3.0]}]))


def test_the_sensitivity_grid_of_the_docs_is_the_simulator_s_study():
    """docs/examples/sensitivity_grid.toml: 14 variants x 3 seeds x 4 delays; its first
    variant is the H-MAN preset itself, and each variant changes what its label says."""
    from pathlib import Path

    from dsest.ingest.synth.preset import hman
    from dsest.jobs.sweep import load_grid

    path = Path(__file__).resolve().parents[2] / "docs" / "examples" / "sensitivity_grid.toml"
    spec = load_grid(path)
    assert spec.size == 3 * 4 * 14 and spec.summary_keys == ("seed", "protocol.delays_s", "variant")
    configs = configurations(spec)
    by_label = {spec.labels(c.index)["variant"]: c.config for c in configs[:14]}
    preset = synth_config.validate(hman())
    assert by_label["H-MAN preset"].axis == preset.axis
    assert by_label["H-MAN preset"].noise == preset.noise
    assert by_label["ideal"].ideal and not by_label["H-MAN preset"].ideal
    assert all(a.coulomb1 == a.coulomb2 == 0.3 for a in by_label["friction 0.3 N"].axis.values())
    assert by_label["Y axis as X"].axis["y"] == preset.axis["x"]
    assert by_label["no spread"].noise.k0_spread == 0 == by_label["no spread"].noise.friction_spread
    assert by_label["novice frictionless"].axis["x"].coulomb2 == 0
    assert by_label["novice frictionless"].axis["x"].coulomb1 == preset.axis["x"].coulomb1
    assert {c.config.protocol.delays_s for c in configs} == {(0.0,), (0.08,), (0.16,), (0.32,)}
    assert all(c.config.protocol.repeats == 10 and len(c.config.protocol.k0) == 2 for c in configs)


def test_the_grid_in_docs_sweeps_md_parses_as_documented():
    import re
    import tomllib
    from pathlib import Path

    text = (Path(__file__).resolve().parents[2] / "docs" / "sweeps.md").read_text()
    block = re.search(r"```toml\n(.*?)```", text, re.S)
    assert block is not None
    spec = parse_grid(tomllib.loads(block.group(1)), "docs/sweeps.md")
    assert spec.size == 4 * 2 * 3 * 3 * 50 and "4 × 2 × 3 × 3 × 50 = 3600" in text
    assert spec.summary_keys[3] == "robot"


def test_an_interrupted_finish_keeps_the_old_outputs_whole_and_the_new_parts(tmp_path, monkeypatch):
    import dsest.jobs.sweep as sweep_module

    out = tmp_path / "sweep"
    (tmp_path / "sweep").mkdir()
    (out / "notes.txt").write_text("mine")
    sweep(parse_grid(grid(grid={"noise.force_sd": [0.05, 0.3]})), out, JobContext("test"))
    before = {
        name: (out / name).read_bytes()
        for name in (RESULTS, "summary.csv", "summary.md", "ape_noise.force_sd.png")
    }
    real = sweep_module.finish

    def interrupted(*args, **kwargs):
        real(*args, **kwargs)  # every new file written into the staging folder, then Ctrl-C
        raise KeyboardInterrupt

    monkeypatch.setattr(sweep_module, "finish", interrupted)
    other = parse_grid(grid(grid={"axis.x.coulomb1": [0.0, 0.1]}))
    with pytest.raises(KeyboardInterrupt):
        sweep(other, out, JobContext("test"))
    assert {name: (out / name).read_bytes() for name in before} == before
    assert not (out / "ape_axis.x.coulomb1.png").exists()
    assert len(existing_parts(out / PARTS)) == 4  # both grids' parts kept: the new one resumes
    monkeypatch.setattr(sweep_module, "finish", real)
    resumed = sweep(other, out, JobContext("test"))
    assert (resumed.computed, resumed.skipped) == (0, 2)
    names = {p.name for p in out.iterdir()}
    assert "ape_axis.x.coulomb1.png" in names
    assert "ape_noise.force_sd.png" not in names  # the old grid's figure went with it
    assert (out / "notes.txt").read_text() == "mine"
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".sweep.")]  # nor a lock


def test_the_users_files_in_a_sweep_folder_survive_runs_reruns_and_force(tmp_path):
    """Whatever their names (a report's, KEY=VALUE, observer_x), in the folder or in
    ``parts/`` (a file there without a part record is not a part), the user's files stay;
    only a file in the sweep's own places (results, summaries, figures) is refused."""
    out = tmp_path / "sweep"
    (out / PARTS / "subject=S01").mkdir(parents=True)
    mine = {
        "notes.txt": "mine",
        "index.html": "mine",
        "observer_x": "mine",
        "subject=S01/session=1/trials.parquet": "mine",
        f"{PARTS}/notes.parquet": "mine",
        f"{PARTS}/subject=S01/part-0.parquet": "mine",
    }
    for name, text in mine.items():
        (out / name).parent.mkdir(parents=True, exist_ok=True)
        (out / name).write_text(text)
    spec = parse_grid(grid(grid={"noise.force_sd": [0.05, 0.3]}))
    for force in (False, False, True):
        done = sweep(spec, out, JobContext("test"), force=force)
        assert done.computed == (0 if done.skipped else 2)
        assert {name: (out / name).read_text() for name in mine} == mine
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sweep"]  # no lock file


@pytest.mark.parametrize("name", ["summary.md", "ape_noise.force_sd.png", RESULTS])
def test_a_file_dsest_did_not_write_in_a_sweeps_place_is_refused_before_any_work(tmp_path, name):
    out = tmp_path / "sweep"
    out.mkdir()
    (out / name).write_text("the user's")
    with pytest.raises(ConfigError, match="move it out") as refused:
        sweep(parse_grid(grid(grid={"noise.force_sd": [0.05, 0.3]})), out, JobContext("test"))
    assert str(out / name) in str(refused.value)
    assert sorted(p.name for p in out.iterdir()) == [name]  # no part computed
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sweep"]
    (out / name).unlink()
    (out / PARTS).write_text("the user's")
    with pytest.raises(ConfigError, match="not a folder"):
        sweep(parse_grid(grid(grid={"noise.force_sd": [0.05, 0.3]})), out, JobContext("test"))


# -- size guards: counted before anything is built, refused with the estimate ---------------

#: Ten keys of ten levels: 10**10 configurations.
HUGE = {
    key: [round(0.01 * i, 2) for i in range(1, 11)]
    for key in (
        "noise.force_sd",
        "noise.k0_spread",
        "noise.friction_spread",
        "axis.x.coulomb1",
        "axis.x.coulomb2",
        "axis.y.coulomb1",
        "axis.y.coulomb2",
        "noise.position_sd",
    )
}
HUGE.update({"seed": list(range(10)), "axis.x.m1": [1.0 + 0.1 * i for i in range(10)]})


@pytest.fixture
def memory_16gib(monkeypatch):
    """The guards see 16 GiB available, whatever the machine has now."""
    from dsest.ingest import guards

    monkeypatch.setattr(guards, "available_memory", lambda: 16 << 30)


@pytest.mark.parametrize(
    "tables, where, count",
    [
        (grid(grid=HUGE), "[grid]", "10,000,000,000 configurations"),
        (
            grid(sample={"n": 10**12, "ranges": {"noise.force_sd": [0.0, 0.5]}}),
            "[sample] n",
            "1,000,000,000,000 configurations",
        ),
        (
            grid(
                grid={"seed": [0, 1]},
                sample={"n": 10**12, "ranges": {"noise.force_sd": [0.0, 0.5]}},
            ),
            "[grid]",
            "2,000,000,000,000 configurations",
        ),
        (
            grid(
                grid={
                    "seed": list(range(100_000)),
                    "noise.force_sd": [0.01 * i for i in range(1, 101)],
                }
            ),
            "[grid]",
            "10,000,000 configurations (100,000 x 100 levels)",
        ),
    ],
)
def test_a_grid_too_big_for_the_memory_is_refused_before_any_configuration_exists(
    memory_16gib, tables, where, count
):
    # Before: the 10**10 grid ran on, [sample] n = 10**12 ended in a MemoryError
    import time

    start = time.monotonic()
    with pytest.raises(ConfigError) as err:
        parse_grid(tables, "g.toml")
    assert time.monotonic() - start < 2.0
    assert err.value.key == "grid"
    message = str(err.value)
    assert message.startswith(f"grid: g.toml: {where}: {count}")
    assert "of memory; 16 GiB is available; at most about " in message
    fit = int(message.split("at most about ")[1].split()[0].replace(",", ""))
    # what fits, fits: a grid of that many configurations passes the guard
    assert 100_000 < fit < 10_000_000
    parse_grid(grid(sample={"n": fit, "ranges": {"noise.force_sd": [0.0, 0.5]}}), "g.toml")


def test_a_sweep_that_would_take_too_long_is_refused_with_the_estimate(monkeypatch, tmp_path):
    from dsest.engine import EngineSpec
    from dsest.ingest import guards
    from dsest.jobs.sweep import check_resources

    monkeypatch.setattr(guards, "available_memory", lambda: 1 << 40)
    # 500 000 configurations of one 1000 s trial at 1 kHz: about 6.6 s each, 38 days
    spec = parse_grid(
        {
            "base": {
                "duration_s": 1000.0,
                "protocol": {"axes": ["x"], "k0": [60.0], "delays_s": [0.16], "repeats": 1},
            },
            "sample": {"n": 500_000, "ranges": {"noise.force_sd": [0.0, 0.5]}},
            "estimate": {"methods": ["nwls"]},
        },
        "g.toml",
    )
    with pytest.raises(ConfigError) as err:
        check_resources(spec, EngineSpec())
    message = str(err.value)
    assert message.startswith("grid: g.toml: [sample] n: the sweep (500,000 configurations, about ")
    assert " days on 1 worker, more than the 30 days a run may take; at most about " in message
    fit = int(message.split("at most about ")[1].split()[0].replace(",", ""))
    assert 300_000 < fit < 500_000
    # on 2 workers it fits; the parts already done are left out of the estimate
    check_resources(spec, EngineSpec(jobs=2))
    check_resources(spec, EngineSpec(), done=200_000)


def test_a_sweep_over_the_time_limit_creates_nothing(monkeypatch, tmp_path):
    from dsest import engine

    monkeypatch.setattr(engine, "MAX_RUN_S", 0.01, raising=False)
    spec = parse_grid(grid(grid={"noise.force_sd": [0.05, 0.3]}))
    with pytest.raises(ConfigError, match="more than the 0.01 s a run may take"):
        sweep(spec, tmp_path / "sweep", JobContext("test"))
    assert list(tmp_path.iterdir()) == []


def test_a_configuration_whose_simulation_does_not_fit_is_refused_naming_it(monkeypatch):
    from dsest.engine import EngineSpec
    from dsest.ingest import guards
    from dsest.jobs.sweep import check_resources

    monkeypatch.setattr(guards, "available_memory", lambda: 32 << 20)
    spec = parse_grid(grid(grid={"protocol.repeats": [2, 4000]}), "g.toml")
    with pytest.raises(ConfigError) as err:
        check_resources(spec, EngineSpec(jobs=2))
    assert str(err.value).startswith(
        'grid: g.toml: configuration 1 {"protocol.repeats": '
        "4000}: simulating it (4,000 trials of 300 samples) on "
        "2 workers at once would need "
    )


# -- failed configurations are shown, never hidden ------------------------------------------

#: Delay x coupling stiffness: at 160 ms the dyad is unstable from about 290 N/m on.
COUPLING = {
    "duration_s": 4.0,
    "sample_rate_hz": 100.0,
    "protocol": {"axes": ["x"], "k0": [60.0], "repeats": 1},
}


def test_failed_configurations_are_in_the_summary_table_and_summary_md(tmp_path):
    spec = parse_grid(
        {
            "base": COUPLING,
            "grid": {"protocol.delays_s": [0.0, 0.16], "coupling.k": [100.0, 200.0, 300.0, 400.0]},
        }
    )
    out = tmp_path / "s"
    summary = sweep(spec, out, JobContext("test"))
    assert summary.failed == 2
    table = pl.read_csv(out / "summary.csv", schema_overrides={"level": pl.String})
    status = {
        (r["parameter"], r["level"]): (r["configurations"], r["failed"], r["status"])
        for r in table.filter(pl.col("method") == "nwls").iter_rows(named=True)
    }
    assert status == {
        ("protocol.delays_s", "0"): (4, 0, "ok"),
        ("protocol.delays_s", "0.16"): (4, 2, "2 of 4 failed (unstable)"),
        ("coupling.k", "100"): (2, 0, "ok"),
        ("coupling.k", "200"): (2, 0, "ok"),
        ("coupling.k", "300"): (2, 1, "1 of 2 failed (unstable)"),
        ("coupling.k", "400"): (2, 1, "1 of 2 failed (unstable)"),
    }
    # the medians are of the configurations that ran: one row per method at k = 300
    assert table.filter((pl.col("level") == "300") & (pl.col("method") == "nwls"))[
        "rows"
    ].to_list() == [1]
    md = (out / "summary.md").read_text()
    assert md.startswith("**2 of 8 configurations failed** and are not in the medians")
    assert "| 300 | 2 | " in md and md.count("| 1 of 2 failed (unstable) |") == 2
    failures = md.split("### Failed configurations\n")[1].strip().splitlines()
    assert failures[0] == "| config | protocol.delays_s | coupling.k | reason | message |"
    assert [line.split(" | ")[:4] for line in failures[2:]] == [
        ["| 6", "0.16", "300", "unstable"],
        ["| 7", "0.16", "400", "unstable"],
    ]
    assert "the dyad diverges" in failures[2]


def test_a_level_where_every_configuration_failed_says_so_and_has_no_median(tmp_path):
    spec = parse_grid(
        {
            "base": {**COUPLING, "protocol": {**COUPLING["protocol"], "delays_s": [0.16]}},
            "grid": {"coupling.k": [100.0, 350.0]},
        }
    )
    sweep(spec, tmp_path / "s", JobContext("test"))
    table = pl.read_csv(tmp_path / "s" / "summary.csv", schema_overrides={"level": pl.String})
    failed = table.filter(pl.col("level") == "350")
    assert failed["status"].to_list() == ["failed (unstable)"] * 3
    assert failed["ape_median"].null_count() == 3 and failed["configurations"].to_list() == [1] * 3
    assert (
        "| 350 | 1 | – | – | – | failed (unstable) |" in (tmp_path / "s" / "summary.md").read_text()
    )


def test_a_sweep_without_failures_says_ok_everywhere(tmp_path):
    sweep(
        parse_grid(grid(grid={"noise.force_sd": [0.05, 0.3]})),
        tmp_path / "s",
        JobContext("test"),
    )
    table = pl.read_csv(tmp_path / "s" / "summary.csv")
    assert set(table["status"]) == {"ok"} and set(table["failed"]) == {0}
    md = (tmp_path / "s" / "summary.md").read_text()
    assert md.startswith("### noise.force_sd") and "Failed configurations" not in md


@pytest.mark.parametrize(
    "message, reason",
    [
        (
            "the dyad diverges on axis x at k0 = 60 N/m, delay 160 ms (the linearised plant has 2 "
            "unstable modes): add damping",
            "unstable",
        ),
        ("the simulation produced non-finite x2; the dyad diverges", "unstable"),
        (
            "the plant on axis x at k0 = 1e+06 N/m is too stiff to simulate: its natural",
            "too stiff to simulate",
        ),
        ("a regressor is zero throughout (no excitation)", "no excitation"),
        ("estimate is not finite (nan / 0.0)", "fit not finite"),
        ("something else entirely: with details", "something else entirely"),
    ],
)
def test_failure_reasons(message, reason):
    from dsest.jobs.sweep import failure_reason

    assert failure_reason(message) == reason
