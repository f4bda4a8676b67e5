"""``dsest ingest csv | mcap | mat`` end to end: single trials, manifests, parallel reads,
provenance, an independently written ROS 2 recording, and every malformed input."""

import hashlib
import json

import numpy as np
import polars as pl
import pyarrow as pa
import pyarrow.ipc as ipc
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner

from dsest import provenance
from dsest.cli.main import cli
from dsest.ingest import schema
from tests.ingest.logdata import dyad_trials

CSV_MAPPING = """
[[source]]
name = "expert"
role = "expert"
time = { column = "time_ms", unit = "ms" }
x1 = { column = "pos_{axis}_mm", scale = 0.001 }
f1 = { column = "force_{axis}" }
x2_hat = { column = "remote_{axis}_mm", scale = 0.001 }

[[source]]
name = "novice"
role = "novice"
time = { column = "t_s", unit = "s" }
x2 = { column = "pos_{axis}_mm", scale = 0.001 }
f2 = { column = "force_{axis}", scale = -1.0 }
"""


def _invoke(args, **kwargs):
    return CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False, **kwargs)


def _ok(args):
    result = _invoke(["-q", *args])
    assert result.exit_code == 0, result.output
    return result


def _write_csv_logs(folder, table, rate=200.0, offset_s=3.25, seed=0, name=None):
    """Expert CSV (ms, mm) and novice CSV (s, mm, sensor sign) at jittered ``rate``."""
    rng = np.random.default_rng(seed)
    t = schema.signal_array(table, "t")
    axis = table.column("axis")[0].as_py()
    name = name or schema.trial_id_of(table)

    def instants():
        steps = (1 + rng.uniform(-0.2, 0.2, int(t[-1] * rate))) / rate
        s = np.concatenate([[0.0], np.cumsum(steps)])
        return s[s <= t[-1]]

    def at(col, s):
        return np.interp(s, t, schema.signal_array(table, col))

    te, tn = instants(), instants()
    expert = folder / f"{name}_expert.csv"
    novice = folder / f"{name}_novice.csv"
    pl.DataFrame(
        {
            "time_ms": (te + 10.0) * 1e3,
            f"pos_{axis}_mm": at("x1", te) * 1e3,
            f"force_{axis}": at("f1", te),
            f"remote_{axis}_mm": at("x2_hat", te) * 1e3,
        }
    ).write_csv(expert, float_precision=7)
    pl.DataFrame(
        {
            "t_s": tn + 10.0 - offset_s,
            f"pos_{axis}_mm": at("x2", tn) * 1e3,
            f"force_{axis}": -at("f2", tn),
        }
    ).write_csv(novice, float_precision=9)
    return expert, novice


@pytest.fixture(scope="module")
def trials():
    return dyad_trials(
        [("x", 60.0, 0.08), ("y", 120.0, 0.16), ("x", 120.0, 0.0), ("y", 60.0, 0.32)],
        duration_s=15.0,
        force_sd=0.01,
        position_sd=5e-6,
    )


@pytest.fixture
def logs(tmp_path, trials):
    (tmp_path / "map.toml").write_text(CSV_MAPPING)
    sub = tmp_path / "logs"
    sub.mkdir()
    rows = []
    for i, table in enumerate(trials):
        expert, novice = _write_csv_logs(sub, table, seed=i, offset_s=3.25 + i)
        rows.append(
            {
                "trial_id": schema.trial_id_of(table),
                "expert": f"logs/{expert.name}",
                "novice": f"logs/{novice.name}",
                "axis": table.column("axis")[0].as_py(),
                "delay_s": table.column("delay_s")[0].as_py(),
                "k0_nominal": table.column("k0_nominal")[0].as_py(),
                "repeat": i,
                "novice_offset_s": 3.25 + i,
            }
        )
    # manifest rows out of trial_id order: the output is sorted anyway
    pl.DataFrame(rows[::-1]).write_csv(tmp_path / "manifest.csv")
    return tmp_path


def test_single_trial_from_files(logs, trials):
    table = trials[0]
    out = logs / "one.parquet"
    _ok(
        [
            "ingest",
            "csv",
            logs / "logs" / "x-k060-d080-r00_expert.csv",
            logs / "logs" / "x-k060-d080-r00_novice.csv",
            "--mapping",
            logs / "map.toml",
            "--axis",
            "x",
            "--delay",
            "0.08",
            "--k0",
            "60",
            "--repeat",
            "3",
            "--trial-id",
            "first",
            "-o",
            out,
        ]
    )
    # the mapping's novice offset is 0 here; the files' novice clock is 3.25 s behind
    got = pq.read_table(out)
    assert got.column_names[:12] == list(schema.NAMES)
    assert "delay_nominal_s" in got.column_names
    schema.validate_trial(got, str(out))
    row = got.slice(0, 1).to_pylist()[0]
    assert (
        row["trial_id"],
        row["axis"],
        row["delay_s"],
        row["k0_nominal"],
        row["repeat"],
        row["delay_nominal_s"],
    ) == ("first", "x", 0.08, 60.0, 3, 0.08)
    assert pq.ParquetFile(out).num_row_groups == 1
    # no packet timestamps in the mapping: the fixed-shift observer, and no delay columns
    assert set(got.column("observer").to_pylist()) == {"shift"}
    assert "delay_x1_tilde_s" not in got.column_names
    t = got.column("t").to_numpy()
    assert t[0] == 0.0 and np.allclose(np.diff(t), t[1])
    x1 = np.interp(t, schema.signal_array(table, "t"), schema.signal_array(table, "x1"))
    assert np.max(np.abs(got.column("x1").to_numpy() - x1)) < 1e-4  # noise + interpolation


def test_manifest_relative_paths_sorted_output_and_provenance(
    logs, trials, monkeypatch, tmp_path_factory
):
    elsewhere = tmp_path_factory.mktemp("cwd")
    monkeypatch.chdir(elsewhere)  # relative paths resolve against the manifest, not the cwd
    out = elsewhere / "trials.parquet"
    _ok(
        [
            "ingest",
            "csv",
            "--manifest",
            logs / "manifest.csv",
            "--mapping",
            logs / "map.toml",
            "-o",
            out,
        ]
    )
    pf = pq.ParquetFile(out)
    assert pf.num_row_groups == 4
    ids = [pf.read_row_group(i).column("trial_id")[0].as_py() for i in range(4)]
    assert ids == sorted(schema.trial_id_of(t) for t in trials)
    prov = provenance.decode(pf.schema_arrow.metadata)
    step = prov["steps"][0]
    assert step["step"] == "ingest csv" and prov["schema"] == "trials"
    inputs = {i["path"]: i["sha256"] for i in step["inputs"]}
    assert len(inputs) == 2 + 8
    for path, digest in inputs.items():
        assert hashlib.sha256(open(path, "rb").read()).hexdigest() == digest
    assert step["config"]["mapping"]["source"][0]["x1"]["column"] == "pos_{axis}_mm"
    offsets = {t["trial_id"]: t["offsets"]["novice"] for t in step["config"]["trials"]}
    assert offsets["y-k120-d160-r01"] == pytest.approx(3.25 + 1)


def test_estimates_match_the_source_trials(logs, trials, tmp_path):
    _ok(
        [
            "ingest",
            "csv",
            "--manifest",
            logs / "manifest.csv",
            "--mapping",
            logs / "map.toml",
            "-o",
            tmp_path / "t.parquet",
        ]
    )
    _ok(["estimate", tmp_path / "t.parquet", "-o", tmp_path / "r.parquet"])
    from tests.builders import write_trials

    write_trials(tmp_path / "direct.parquet", trials)
    _ok(["estimate", tmp_path / "direct.parquet", "-o", tmp_path / "d.parquet"])
    j = pl.read_parquet(tmp_path / "d.parquet").join(
        pl.read_parquet(tmp_path / "r.parquet"), on=["trial_id", "method"]
    )
    assert ((j["k_hat_right"] / j["k_hat"] - 1).abs() < 0.01).all(), j


def test_jobs_do_not_change_the_output(logs, tmp_path):
    for jobs in (1, 2):
        _ok(
            [
                "ingest",
                "csv",
                "--manifest",
                logs / "manifest.csv",
                "--mapping",
                logs / "map.toml",
                "--jobs",
                jobs,
                "--delay",
                "auto",
                "-o",
                tmp_path / f"j{jobs}.parquet",
            ]
        )
    a, b = (pq.read_table(tmp_path / f"j{j}.parquet") for j in (1, 2))
    assert a.equals(b)
    assert pq.ParquetFile(tmp_path / "j2.parquet").num_row_groups == 4


def test_stdout_is_an_arrow_stream(logs):
    result = CliRunner().invoke(
        cli,
        [
            "-q",
            "ingest",
            "csv",
            "--manifest",
            str(logs / "manifest.csv"),
            "--mapping",
            str(logs / "map.toml"),
            "-o",
            "-",
        ],
    )
    assert result.exit_code == 0
    table = ipc.open_stream(pa.py_buffer(result.stdout_bytes)).read_all()
    assert len(set(table.column("trial_id").to_pylist())) == 4


def _bad(args, out, name_in_message):
    """Exit 3, one line naming ``name_in_message``, and no output written."""
    result = _invoke(["-q", *args, "-o", out])
    assert result.exit_code == 3, result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ")
    assert "Traceback" not in result.output
    assert str(name_in_message) in lines[0]
    assert not out.exists()
    return lines[0]


def test_malformed_csv_inputs(logs, tmp_path):
    base = ["ingest", "csv", "--manifest", logs / "manifest.csv", "--mapping", logs / "map.toml"]
    expert = logs / "logs" / "y-k120-d160-r01_expert.csv"
    good = expert.read_text().splitlines()
    # a text value in a numeric column
    lines = list(good)
    cells = lines[40].split(",")
    cells[2] = "n/a"
    lines[40] = ",".join(cells)
    expert.write_text("\n".join(lines) + "\n")
    line = _bad(base, tmp_path / "a.parquet", expert)
    assert "'n/a'" in line and "force_y" in line and "data row 40" in line
    assert "trial 'y-k120-d160-r01'" in line
    # duplicate timestamps
    lines = list(good)
    cells = lines[41].split(",")
    cells[0] = lines[40].split(",")[0]
    lines[41] = ",".join(cells)
    expert.write_text("\n".join(lines) + "\n")
    line = _bad(base, tmp_path / "b.parquet", expert)
    assert "duplicate timestamp" in line
    # a gap longer than the limit
    expert.write_text("\n".join(good[:500] + good[700:]) + "\n")
    line = _bad(base, tmp_path / "c.parquet", expert)
    assert "column 'x1'" in line or "column 'f1'" in line
    assert "no samples for" in line and "from t = 2.4" in line
    ok = _invoke(["-q", *base, "--max-gap", "1.5", "-o", tmp_path / "bridged.parquet"])
    assert ok.exit_code == 0, ok.output
    # an existing good output is never replaced by a failed run
    expert.write_text("\n".join(good[:3]) + "\nxx\n")
    previous = (tmp_path / "bridged.parquet").read_bytes()
    result = _invoke([*base, "-o", tmp_path / "bridged.parquet"])
    assert result.exit_code == 3
    assert (tmp_path / "bridged.parquet").read_bytes() == previous


def test_mapping_errors_name_key_and_file(logs, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(CSV_MAPPING.replace("scale = -1.0", "scael = -1.0"))
    args = ["ingest", "csv", "--manifest", logs / "manifest.csv", "--mapping", bad]
    line = _bad(args, tmp_path / "o.parquet", bad)
    assert "mapping key source 'novice'.f2.scael: unknown key" in line
    missing = tmp_path / "missing.toml"
    missing.write_text(CSV_MAPPING.replace('"remote_{axis}_mm"', '"received_{axis}_mm"'))
    line = _bad(
        ["ingest", "csv", "--manifest", logs / "manifest.csv", "--mapping", missing],
        tmp_path / "o.parquet",
        "x-k060-d080-r00_expert.csv",
    )
    assert "x2_hat.column: no column 'received_x_mm'" in line


def test_manifest_errors(logs, tmp_path):
    manifest = pl.read_csv(logs / "manifest.csv")
    cases = [
        (manifest.with_columns(pl.lit("z").alias("axis")), "column 'axis': is 'z'"),
        (manifest.with_columns(pl.lit("soon").alias("delay_s")), "is 'soon', not a number"),
        (manifest.with_columns(pl.lit("x").alias("trial_id")), "duplicate trial id"),
        (manifest.with_columns(pl.lit("nowhere.csv").alias("novice")), "no such file"),
        (manifest.drop("novice"), "missing manifest column"),
    ]
    for i, (frame, expect) in enumerate(cases):
        path = logs / f"bad{i}.csv"
        frame.write_csv(path)
        line = _bad(
            ["ingest", "csv", "--manifest", path, "--mapping", logs / "map.toml"],
            tmp_path / f"o{i}.parquet",
            path,
        )
        assert expect in line, line


def test_usage_errors_exit_2(logs, tmp_path):
    expert = logs / "logs" / "x-k060-d080-r00_expert.csv"
    novice = logs / "logs" / "x-k060-d080-r00_novice.csv"
    m = logs / "map.toml"
    cases = [
        ([expert, novice, "--manifest", logs / "manifest.csv"], "not both"),
        ([], "give the log FILES"),
        ([expert, "--axis", "x", "--delay", "0"], "give 2 file(s)"),
        ([expert, novice, "--delay", "0"], "--axis"),
        ([expert, novice, "--axis", "x"], "--delay"),
        ([expert, novice, "--axis", "x", "--delay", "soon"], "number of seconds or 'auto'"),
        ([expert, novice, "--axis", "x", "--delay", "0", "--max-gap", "0"], "--max-gap"),
        ([expert, novice, "--axis", "x", "--delay", "0", "--rate", "-5"], "--rate"),
    ]
    for args, expect in cases:
        result = _invoke(["ingest", "csv", *args, "--mapping", m, "-o", tmp_path / "o.parquet"])
        assert result.exit_code == 2, (args, result.output)
        assert expect in result.output, (args, result.output)
        assert not (tmp_path / "o.parquet").exists()


# -- MCAP and .mat through the command line ---------------------------------------------

SEP = "=" * 80
HEADER = f"{SEP}\nMSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n"
VEC = "float64 x\nfloat64 y\nfloat64 z\n"
POSE = (
    "std_msgs/Header header\ngeometry_msgs/Pose pose\n"
    + HEADER
    + f"{SEP}\nMSG: geometry_msgs/Pose\nPoint position\nQuaternion orientation\n"
    + f"{SEP}\nMSG: geometry_msgs/Point\n{VEC}"
    + f"{SEP}\nMSG: geometry_msgs/Quaternion\nfloat64 x 0\nfloat64 y 0\nfloat64 z 0\n"
    "float64 w 1\n"
)
POINT = (
    "std_msgs/Header header\ngeometry_msgs/Point point\n"
    + HEADER
    + f"{SEP}\nMSG: geometry_msgs/Point\n{VEC}"
)
WRENCH = (
    "std_msgs/Header header\ngeometry_msgs/Wrench wrench\n"
    + HEADER
    + f"{SEP}\nMSG: geometry_msgs/Wrench\nVector3 force\nVector3 torque\n"
    + f"{SEP}\nMSG: geometry_msgs/Vector3\n{VEC}"
)
JOINTS = (
    "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\n"
    "float64[] effort\n" + HEADER
)

ROS2_MAPPING = """
[[source]]
role = "expert"
time = { field = "header.stamp" }
x1 = { topic = "/hman/expert/pose", field = "pose.position.{axis}" }
f1 = { topic = "/hman/expert/wrench", field = "wrench.force.{axis}" }
x2_hat = { topic = "/hman/expert/remote", field = "point.{axis}" }

[[source]]
role = "novice"
time = { field = "header.stamp", offset_s = -0.75 }
x2 = { topic = "/hman/novice/joint_states", field = "position", joint = "hman_{axis}" }
f2 = { topic = "/hman/novice/joint_states", field = "effort", joint = "hman_{axis}" }
"""


def _write_ros2(path_expert, path_novice, table, rate=100.0):
    """One trial as two ROS 2 bags written with mcap_ros2.writer (standard message types)."""
    from mcap_ros2.writer import Writer

    t = schema.signal_array(table, "t")
    axis = table.column("axis")[0].as_py()
    s = np.arange(0.0, t[-1], 1.0 / rate)

    def at(col):
        return np.interp(s, t, schema.signal_array(table, col))

    def stamp(sec):
        ns = int(round(sec * 1e9))
        return {"sec": ns // 10**9, "nanosec": ns % 10**9}, ns

    def vec(v):
        out = {"x": 0.0, "y": 0.0, "z": 0.0}
        out[axis] = float(v)
        return out

    x1, f1, x2h, x2, f2 = (at(c) for c in ("x1", "f1", "x2_hat", "x2", "f2"))
    with open(path_expert, "wb") as fh:
        w = Writer(fh)
        pose = w.register_msgdef("geometry_msgs/msg/PoseStamped", POSE)
        wrench = w.register_msgdef("geometry_msgs/msg/WrenchStamped", WRENCH)
        point = w.register_msgdef("geometry_msgs/msg/PointStamped", POINT)
        for i, sec in enumerate(s + 1.7e9):
            st, ns = stamp(sec)
            h = {"stamp": st, "frame_id": "base"}
            w.write_message(
                "/hman/expert/pose",
                pose,
                {"header": h, "pose": {"position": vec(x1[i])}},
                log_time=ns,
            )
            w.write_message(
                "/hman/expert/wrench",
                wrench,
                {"header": h, "wrench": {"force": vec(f1[i])}},
                log_time=ns,
            )
            w.write_message(
                "/hman/expert/remote", point, {"header": h, "point": vec(x2h[i])}, log_time=ns
            )
        w.finish()
    with open(path_novice, "wb") as fh:
        w = Writer(fh)
        joints = w.register_msgdef("sensor_msgs/msg/JointState", JOINTS)
        k = "xy".index(axis)
        for i, sec in enumerate(s + 1.7e9 + 0.75):  # the novice's clock is 0.75 s ahead
            st, ns = stamp(sec)
            pos, eff = [0.0, 0.0], [0.0, 0.0]
            pos[k], eff[k] = x2[i], f2[i]
            w.write_message(
                "/hman/novice/joint_states",
                joints,
                {
                    "header": {"stamp": st, "frame_id": ""},
                    "name": ["hman_x", "hman_y"],
                    "position": pos,
                    "velocity": [],
                    "effort": eff,
                },
                log_time=ns,
            )
        w.finish()


def test_ros2_bags_by_an_independent_writer_match_ground_truth(tmp_path):
    """Done when: an MCAP with standard ROS 2 types, a mapping naming its topics and fields,
    and ``dsest ingest mcap`` give estimates as close to the ground truth (k0_true) as the
    simulator's own output."""
    from dsest.ingest.synth.config import merge, validate
    from dsest.ingest.synth.preset import hman
    from dsest.jobs.synth import iter_synth_trials
    from tests.builders import write_trials

    config = validate(
        merge(
            hman(),
            {
                "seed": 4,
                "duration_s": 20.0,
                "protocol": {
                    "axes": ["x", "y"],
                    "k0": [60.0],
                    "delays_s": [0.08, 0.32],
                    "repeats": 1,
                },
            },
        )
    )
    sims = list(iter_synth_trials(config))
    write_trials(tmp_path / "direct.parquet", sims)
    (tmp_path / "ros2.toml").write_text(ROS2_MAPPING)
    rows = []
    for table in sims:
        tid = schema.trial_id_of(table)
        _write_ros2(tmp_path / f"{tid}_e.mcap", tmp_path / f"{tid}_n.mcap", table)
        rows.append(
            {
                "trial_id": tid,
                "expert": f"{tid}_e.mcap",
                "novice": f"{tid}_n.mcap",
                "axis": table.column("axis")[0].as_py(),
                "delay_s": table.column("delay_s")[0].as_py(),
                "k0_nominal": table.column("k0_nominal")[0].as_py(),
            }
        )
    pl.DataFrame(rows).write_csv(tmp_path / "manifest.csv")
    _ok(
        [
            "ingest",
            "mcap",
            "--manifest",
            tmp_path / "manifest.csv",
            "--mapping",
            tmp_path / "ros2.toml",
            "-o",
            tmp_path / "logs.parquet",
        ]
    )
    k0_true = {schema.trial_id_of(t): float(t.column("k0_true")[0].as_py()) for t in sims}
    ape = {}
    for name in ("direct", "logs"):
        _ok(["estimate", tmp_path / f"{name}.parquet", "-o", tmp_path / f"{name}_r.parquet"])
        r = pl.read_parquet(tmp_path / f"{name}_r.parquet")
        ape[name] = {
            (row["trial_id"], row["method"]): abs(row["k_hat"] - k0_true[row["trial_id"]])
            / k0_true[row["trial_id"]]
            * 100
            for row in r.iter_rows(named=True)
        }
    assert set(ape["logs"]) == set(ape["direct"]) and len(ape["logs"]) == 12
    for key, direct in ape["direct"].items():
        assert abs(ape["logs"][key] - direct) < 0.5, (key, direct, ape["logs"][key])


def test_malformed_mcap_inputs(tmp_path, trials):
    table = trials[0]
    expert, novice = tmp_path / "e.mcap", tmp_path / "n.mcap"
    _write_ros2(expert, novice, table)
    (tmp_path / "ros2.toml").write_text(ROS2_MAPPING)
    args = [
        "ingest",
        "mcap",
        expert,
        novice,
        "--mapping",
        tmp_path / "ros2.toml",
        "--axis",
        "x",
        "--delay",
        "0.08",
    ]
    assert _invoke(["-q", *args, "-o", tmp_path / "ok.parquet"]).exit_code == 0
    # a topic missing from the file
    wrong = tmp_path / "wrong.toml"
    wrong.write_text(ROS2_MAPPING.replace("/hman/expert/remote", "/hman/expert/received"))
    line = _bad(
        ["ingest", "mcap", expert, novice, "--mapping", wrong, "--axis", "x", "--delay", "0.08"],
        tmp_path / "a.parquet",
        expert,
    )
    assert "no messages on topic '/hman/expert/received'" in line
    assert "/hman/expert/remote" in line
    # a truncated recording
    data = novice.read_bytes()
    novice.write_bytes(data[: len(data) * 2 // 3])
    line = _bad(args, tmp_path / "b.parquet", novice)
    assert "not a readable MCAP file" in line


def test_mat_logs_through_the_command(tmp_path, trials):
    from scipy.io import savemat

    table = trials[1]
    t = schema.signal_array(table, "t")
    s = np.arange(0.0, t[-1], 0.002)

    def at(col):
        return np.interp(s, t, schema.signal_array(table, col))[:, None]

    savemat(
        tmp_path / "e.mat",
        {
            "hebi": {
                "time": s[:, None] * 1e3,
                "position": np.hstack([0 * at("x1"), at("x1")]),
                "force": np.hstack([0 * at("f1"), at("f1")]),
            },
            "rx": {"Time": s[:, None] * 1e3, "Data": at("x2_hat")},
        },
    )
    savemat(tmp_path / "n.mat", {"t": s * 1e3, "x": at("x2"), "f": at("f2")})
    (tmp_path / "m.toml").write_text("""
[[source]]
role = "expert"
time = { variable = "hebi.time", unit = "ms" }
x1 = { variable = "hebi.position", index = 1 }
f1 = { variable = "hebi.force", index = 1 }
x2_hat = { variable = "rx" }
[[source]]
role = "novice"
time = { variable = "t", unit = "ms" }
x2 = { variable = "x" }
f2 = { variable = "f" }
""")
    out = tmp_path / "mat.parquet"
    _ok(
        [
            "ingest",
            "mat",
            tmp_path / "e.mat",
            tmp_path / "n.mat",
            "--mapping",
            tmp_path / "m.toml",
            "--axis",
            "y",
            "--delay",
            "0.16",
            "-o",
            out,
        ]
    )
    got = pq.read_table(out)
    assert abs(got.column("t").to_numpy()[1] - 0.002) < 1e-12
    tt = got.column("t").to_numpy()
    want = np.interp(tt, t, schema.signal_array(table, "x2_hat"))
    assert np.max(np.abs(got.column("x2_hat").to_numpy() - want)) < 1e-5
    prov = provenance.decode(pq.ParquetFile(out).schema_arrow.metadata)
    assert json.dumps(prov)  # serialisable, and names the two logs
    assert {i["path"] for i in prov["steps"][0]["inputs"]} >= {
        str(tmp_path / "e.mat"),
        str(tmp_path / "n.mat"),
    }


def test_manifest_windows_cut_trials_out_of_longer_logs(logs, tmp_path):
    """start_s / end_s (expert clock) cut one trial; the samples before start_s are real
    history for the derived x1_tilde, not zeros."""
    manifest = (
        pl.read_csv(logs / "manifest.csv")
        .filter(pl.col("trial_id") == "x-k060-d080-r00")
        .with_columns(pl.lit(14.0).alias("start_s"), pl.lit(21.5).alias("end_s"))
    )
    manifest.write_csv(logs / "window.csv")
    _ok(
        [
            "ingest",
            "csv",
            "--manifest",
            logs / "window.csv",
            "--mapping",
            logs / "map.toml",
            "-o",
            tmp_path / "w.parquet",
        ]
    )
    got = pq.read_table(tmp_path / "w.parquet")
    t = got.column("t").to_numpy()
    assert t[0] == 0.0 and abs(t[-1] - 7.5) < 0.006
    x1, x1_tilde = got.column("x1").to_numpy(), got.column("x1_tilde").to_numpy()
    assert np.all(x1_tilde[:10] != 0.0)
    lag = int(round(0.16 / t[1]))  # x1_tilde(t) = x1(t - 2 delta)
    assert np.max(np.abs(x1_tilde[lag:] - x1[:-lag])) < 2e-4
    manifest.with_columns(pl.lit(13.0).alias("end_s")).write_csv(logs / "bad_window.csv")
    line = _bad(
        ["ingest", "csv", "--manifest", logs / "bad_window.csv", "--mapping", logs / "map.toml"],
        tmp_path / "b.parquet",
        logs / "bad_window.csv",
    )
    assert "column 'end_s'" in line and "not after start_s" in line


def test_mcap_jobs_use_processes_and_do_not_change_the_output(tmp_path, trials):
    (tmp_path / "ros2.toml").write_text(ROS2_MAPPING)
    rows = []
    for table in trials[:3]:
        tid = schema.trial_id_of(table)
        _write_ros2(tmp_path / f"{tid}_e.mcap", tmp_path / f"{tid}_n.mcap", table)
        rows.append(
            {
                "trial_id": tid,
                "expert": f"{tid}_e.mcap",
                "novice": f"{tid}_n.mcap",
                "axis": table.column("axis")[0].as_py(),
                "delay_s": table.column("delay_s")[0].as_py(),
            }
        )
    pl.DataFrame(rows).write_csv(tmp_path / "manifest.csv")
    for jobs in (1, 2):
        _ok(
            [
                "ingest",
                "mcap",
                "--manifest",
                tmp_path / "manifest.csv",
                "--mapping",
                tmp_path / "ros2.toml",
                "--jobs",
                jobs,
                "--delay",
                "auto",
                "-o",
                tmp_path / f"j{jobs}.parquet",
            ]
        )
    a, b = (pq.read_table(tmp_path / f"j{j}.parquet") for j in (1, 2))
    assert a.equals(b) and len(set(a.column("trial_id").to_pylist())) == 3
    # an error in a worker process still names file and trial, and writes nothing
    (tmp_path / rows[1]["novice"]).write_bytes(b"not an mcap file at all")
    line = _bad(
        [
            "ingest",
            "mcap",
            "--manifest",
            tmp_path / "manifest.csv",
            "--mapping",
            tmp_path / "ros2.toml",
            "--jobs",
            "2",
        ],
        tmp_path / "j3.parquet",
        rows[1]["novice"],
    )
    assert f"trial '{rows[1]['trial_id']}'" in line and "not a readable MCAP file" in line


def _single(logs, *extra):
    return [
        "ingest",
        "csv",
        logs / "logs" / "x-k060-d080-r00_expert.csv",
        logs / "logs" / "x-k060-d080-r00_novice.csv",
        "--mapping",
        logs / "map.toml",
        "--axis",
        "x",
        "--k0",
        "60",
        *extra,
    ]


def test_a_far_timestamp_exits_3_naming_file_row_and_value(logs, tmp_path):
    expert = logs / "logs" / "x-k060-d080-r00_expert.csv"
    good = expert.read_text()
    lines = good.splitlines()
    cells = lines[-1].split(",")
    cells[0] = "1e12"  # time_ms of the last row: 31 years after the others
    lines[-1] = ",".join(cells)
    expert.write_text("\n".join(lines) + "\n")
    try:
        line = _bad(_single(logs, "--delay", "0.08"), tmp_path / "far.parquet", expert)
    finally:
        expert.write_text(good)
    assert f"data row {len(lines) - 1}" in line and "1e+09 s" in line
    assert "memory" in line and "time column" in line


def test_a_grid_rate_too_high_for_memory_exits_2_naming_the_option(logs, tmp_path):
    out = tmp_path / "fast.parquet"
    result = _invoke(["-q", *_single(logs, "--delay", "0.08", "--rate", "1e9"), "-o", out])
    assert result.exit_code == 2, result.output
    line = result.output.strip()
    assert "\n" not in line and line.startswith("error: --rate: ") and "memory" in line
    assert not out.exists()


def test_a_delay_longer_than_half_the_trial_is_refused(logs, tmp_path):
    # on the command line: a bad option value (exit 2)
    result = _invoke(["-q", *_single(logs, "--delay", "1e6"), "-o", tmp_path / "a.parquet"])
    assert result.exit_code == 2, result.output
    assert result.output.startswith("error: --delay: delay 1e+06 s is too long")
    # in a manifest: bad input data naming the manifest, the trial and the column (exit 3)
    manifest = pl.read_csv(logs / "manifest.csv").with_columns(
        pl.when(pl.col("trial_id") == "y-k120-d160-r01")
        .then(pl.lit(1e6))
        .otherwise(pl.col("delay_s"))
        .alias("delay_s")
    )
    manifest.write_csv(logs / "long.csv")
    line = _bad(
        ["ingest", "csv", "--manifest", logs / "long.csv", "--mapping", logs / "map.toml"],
        tmp_path / "b.parquet",
        logs / "long.csv",
    )
    assert "trial 'y-k120-d160-r01'" in line and "column 'delay_s'" in line
    assert "round trip" in line


MAT_MAPPING = """
[[source]]
role = "expert"
format = "mat"
time = { variable = "t" }
x1 = { variable = "x1" }
f1 = { variable = "f1" }
x2_hat = { variable = "x2_hat" }
"""

MCAP_MAPPING = """
[[source]]
name = "expert"
role = "expert"
format = "mcap"
x1 = { topic = "/x", field = "point.x" }
f1 = { topic = "/x", field = "point.y" }
x2_hat = { topic = "/x", field = "point.z" }
"""


def _mcap_with_schema(path, data: bytes, name="geometry_msgs/msg/PointStamped"):
    from mcap.writer import Writer

    with open(path, "wb") as fh:
        w = Writer(fh)
        w.start()
        sid = w.register_schema(name, "ros2msg", data)
        cid = w.register_channel("/x", "cdr", sid)
        for i in range(3):
            w.add_message(cid, log_time=i, publish_time=i, data=bytes(48))
        w.finish()
    return path


def _one_clean_line(result, file):
    """Exit 3, a single line naming ``file``, nothing else printed (no decoder noise)."""
    assert result.exit_code == 3, result.output
    out = result.output  # stdout and stderr together
    lines = out.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), out
    assert str(file) in lines[0] and "Traceback" not in out
    assert all(ch.isprintable() for ch in lines[0])
    return lines[0]


@pytest.mark.parametrize(
    "schema_bytes,cause",
    [
        (b"\xff\xfe\x00 not utf-8", "UnicodeDecodeError"),
        (b"this is not a message definition at all!\n", "InvalidResourceName"),
    ],
)
def test_an_mcap_schema_that_does_not_parse_exits_3_naming_the_file(tmp_path, schema_bytes, cause):
    (tmp_path / "map.toml").write_text(MCAP_MAPPING)
    log = _mcap_with_schema(tmp_path / "bad.mcap", schema_bytes)
    result = CliRunner().invoke(
        cli,
        [
            "ingest",
            "mcap",
            str(log),
            "--mapping",
            str(tmp_path / "map.toml"),
            "--axis",
            "x",
            "--delay",
            "0",
            "-o",
            str(tmp_path / "o.parquet"),
        ],
        catch_exceptions=False,
    )
    line = _one_clean_line(result, log)
    assert "topic '/x'" in line and "not a valid message definition" in line and cause in line
    assert "Error processing" not in result.output  # the parser's own print is swallowed


def test_a_damaged_mat_file_exits_3_naming_the_file(tmp_path, trials):
    from scipy.io import savemat

    (tmp_path / "map.toml").write_text(MAT_MAPPING)
    t = schema.signal_array(trials[0], "t")
    log = tmp_path / "e.mat"
    savemat(log, {"t": t, "x1": np.sin(t), "f1": np.cos(t), "x2_hat": np.sin(t)})
    data = bytearray(log.read_bytes())
    data[128:188] = bytes(range(60))  # the first variable's tag and header overwritten
    log.write_bytes(bytes(data))
    result = _invoke(
        [
            "ingest",
            "mat",
            log,
            "--mapping",
            tmp_path / "map.toml",
            "--axis",
            "x",
            "--delay",
            "0",
            "-o",
            tmp_path / "o.parquet",
        ]
    )
    line = _one_clean_line(result, log)
    assert "MATLAB" in line or "mat file" in line
    assert len(line) < 400


def test_binary_csv_content_is_quoted_short_and_escaped(logs, tmp_path):
    expert = logs / "logs" / "x-k060-d080-r00_expert.csv"
    good = expert.read_text()
    lines = good.splitlines()
    cells = lines[5].split(",")
    cells[1] = "\x00\x01\x1b[31m" + "A" * 200  # control characters and a long cell
    lines[5] = ",".join(cells)
    expert.write_text("\n".join(lines) + "\n")
    try:
        result = _invoke(["-q", *_single(logs, "--delay", "0.08"), "-o", tmp_path / "b.parquet"])
    finally:
        expert.write_text(good)
    line = _one_clean_line(result, expert)
    assert "\\x00" in line and "\x1b" not in line and "A" * 61 not in line


def test_a_manifest_that_is_some_other_file_is_not_echoed(logs, tmp_path):
    other = tmp_path / "passwd"
    secret = "root:x:0:0:root:/root:/bin/bash" + ":very-long-first-line" * 10
    other.write_text(secret + "\ndaemon:x:1:1::/usr/sbin:/usr/sbin/nologin\n")
    result = _invoke(
        [
            "-q",
            "ingest",
            "csv",
            "--manifest",
            other,
            "--mapping",
            logs / "map.toml",
            "-o",
            tmp_path / "o.parquet",
        ]
    )
    line = _one_clean_line(result, other)
    assert secret not in line and secret[:70] not in line


def test_an_output_that_does_not_fit_on_the_disk_exits_2(logs, tmp_path, monkeypatch):
    from dsest.ingest import guards

    monkeypatch.setattr(guards, "free_disk", lambda dest: 1000)
    out = tmp_path / "full.parquet"
    result = _invoke(["-q", *_single(logs, "--delay", "0.08"), "-o", out])
    assert result.exit_code == 2, result.output
    line = result.output.strip()
    assert line.startswith("error: --output: trial 'x-k060-d080-r00_expert' would write")
    assert not out.exists()


def test_integer_log_columns_need_an_explicit_scale(logs, tmp_path):
    """An H-MAN logger that writes positions in whole micrometres and forces in ADC counts."""
    expert = logs / "logs" / "x-k060-d080-r00_expert.csv"
    frame = pl.read_csv(expert)
    frame.with_columns(
        pl.col("force_x").mul(1000).round().cast(pl.Int64),
        pl.col("pos_x_mm").mul(1000).round().cast(pl.Int64).alias("pos_x_um"),
    ).write_csv(expert)
    mapping = tmp_path / "um.toml"
    mapping.write_text(
        CSV_MAPPING.replace(
            'x1 = { column = "pos_{axis}_mm", scale = 0.001 }', 'x1 = { column = "pos_{axis}_um" }'
        )
    )
    args = [
        "ingest",
        "csv",
        expert,
        logs / "logs" / "x-k060-d080-r00_novice.csv",
        "--axis",
        "x",
        "--delay",
        "0.08",
        "--k0",
        "60",
    ]
    line = _bad([*args, "--mapping", mapping], tmp_path / "o.parquet", expert)
    assert (
        "mapping key source 'expert'.x1: column 'pos_x_um' holds integers (millimetres or "
        "encoder counts, most likely), not float metres"
    ) in line
    assert "add scale = ... to source 'expert'.x1" in line
    mapping.write_text(
        CSV_MAPPING.replace(
            'x1 = { column = "pos_{axis}_mm", scale = 0.001 }',
            'x1 = { column = "pos_{axis}_um", scale = 1e-6 }',
        )
    )
    line = _bad([*args, "--mapping", mapping], tmp_path / "o.parquet", expert)
    assert "source 'expert'.f1: column 'force_x' holds integers" in line
    assert "not float newtons" in line
    mapping.write_text(
        mapping.read_text().replace(
            'f1 = { column = "force_{axis}" }', 'f1 = { column = "force_{axis}", scale = 0.001 }'
        )
    )
    out = tmp_path / "ok.parquet"
    _ok([*args, "--mapping", mapping, "-o", out])
    got = pq.read_table(out)
    assert got.schema.field("x1").type == pa.float64()
    assert 0.001 < np.ptp(got.column("x1").to_numpy()) < 1.0  # metres, not micrometres
