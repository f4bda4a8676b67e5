"""ROS bags (rosbag2 .db3 and MCAP storage, ROS 1 .bag) written by rosbags' writers from the
emitted MCAP logs (tests/ingest/readers/bags.py): they ingest to the trials of the MCAP round
trip, through the MCAP mapping with format = "rosbag"; and the reader's errors."""

import shutil
import sqlite3
import sys
import warnings

import numpy as np
import polars as pl
import pytest
from rosbags.highlevel import AnyReader

from dsest import api
from dsest.errors import ConfigError, InputError
from dsest.ingest.emit import emit_logs
from dsest.ingest.mapping import parse_mapping
from dsest.ingest.readers.registry import reader_for
from dsest.ingest.readers.rosbag import read
from dsest.jobs.context import JobContext
from dsest.jobs.ingest_logs import IngestConfig, ingest_files
from tests.ingest.logdata import dyad_trials
from tests.ingest.readers.bags import KINDS, bag_logs, bag_name

CONDITIONS = [("x", 60.0, 0.08), ("y", 120.0, 0.32)]
DURATION_S = 12.0
#: k_hat of the bags against the MCAP round trip (the issue's bound) and the simulation.
K_REL_MCAP, K_REL_DIRECT = 0.005, 0.01
COLUMNS = ("t", "x1", "f1", "x2_hat", "x1_tilde", "x2", "f2")


def _estimate(trials):
    with warnings.catch_warnings():  # short trials: excitation flags, not the point here
        warnings.simplefilter("ignore", api.DsestWarning)
        return api.estimate(trials)


def _ingest(manifest, fmt, dest):
    ingest_files(
        manifest.parent / "mapping.toml",
        dest,
        IngestConfig(fmt),
        JobContext("test"),
        manifest=manifest,
    )
    return pl.read_parquet(dest)


@pytest.fixture(scope="module")
def emitted(tmp_path_factory):
    """The MCAP round trip of simulated trials (direct and logged estimates) and the bags
    of every kind written from its logs."""
    root = tmp_path_factory.mktemp("rosbag")
    trials = dyad_trials(CONDITIONS, duration_s=DURATION_S)
    manifest = emit_logs(trials, root / "mcap", "mcap", seed=4)
    logged = _ingest(manifest, "mcap", root / "mcap.parquet")
    direct = pl.concat([pl.from_arrow(t).drop("k0_true") for t in trials])
    return {
        "root": root,
        "manifest": manifest,
        "trials": logged,
        "k_mcap": _estimate(logged),
        "k_direct": _estimate(direct),
        "bags": bag_logs(manifest.parent, root / "bags", KINDS, seed=9),
    }


@pytest.fixture(params=KINDS)
def bags(request, emitted):
    return request.param, emitted["bags"][request.param]


def test_the_bags_are_what_the_test_claims(bags):
    kind, manifest = bags
    first = manifest.parent / pl.read_csv(manifest)["expert"][0]
    assert first.is_dir() != (kind == "ros1")
    with AnyReader([first]) as reader:
        assert {c.msgtype for c in reader.connections} == {
            "geometry_msgs/msg/PoseStamped",
            "geometry_msgs/msg/WrenchStamped",
            "geometry_msgs/msg/PointStamped",
        }
        stamps = []
        for connection, _, data in reader.messages():
            if connection.topic == "/expert/pose":
                msg = reader.deserialize(data, connection.msgtype)
                stamps.append(msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9)
    assert (np.diff(stamps) < 0).sum() > 10  # header stamps out of order in the bag


def test_bags_ingest_to_the_trials_of_the_mcap_round_trip(emitted, bags, tmp_path):
    kind, manifest = bags
    trials = _ingest(manifest, "rosbag", tmp_path / "bags.parquet")
    mcap = emitted["trials"]
    assert trials["trial_id"].to_list() == mcap["trial_id"].to_list()
    for column in COLUMNS:
        assert np.max(np.abs(trials[column].to_numpy() - mcap[column].to_numpy())) < 1e-12
    k = _estimate(trials)
    for other, tol in ((emitted["k_mcap"], K_REL_MCAP), (emitted["k_direct"], K_REL_DIRECT)):
        j = k.join(other, on=["trial_id", "method"], suffix="_o")
        assert j.height == 3 * len(CONDITIONS)
        rel = (j["k_hat"] / j["k_hat_o"] - 1).abs().max()
        assert rel < tol, (kind, rel)


# -- the reader on one bag ---------------------------------------------------------------

EXPERT = {
    "time": {"field": "header.stamp"},
    "x1": {"topic": "/expert/pose", "field": "pose.position.{axis}"},
    "f1": {"topic": "/expert/wrench", "field": "wrench.force.{axis}"},
    "x2_hat": {"topic": "/expert/remote_point", "field": "point.{axis}"},
}
NOVICE = {
    "time": {"field": "header.stamp"},
    "x2": {"topic": "/novice/joint_states", "field": "position", "joint": "axis_{axis}"},
    "f2": {"topic": "/novice/joint_states", "field": "effort", "joint": "axis_{axis}"},
}


def _source(doc, role="expert", axis="x"):
    src = {"role": role, "format": "rosbag", **doc}
    if role == "novice":
        src = {"role": "novice", "format": "rosbag", **doc}
        other = {"role": "expert", "format": "rosbag", **EXPERT}
        return parse_mapping({"source": [other, src]}, "m.toml").sources[1].for_axis(axis)
    return parse_mapping({"source": [src]}, "m.toml").sources[0].for_axis(axis)


@pytest.fixture(scope="module")
def one(emitted):
    """The bags of every kind of the first trial's expert and novice logs."""
    row = pl.read_csv(emitted["manifest"]).row(0, named=True)
    out = {"axis": row["axis"]}
    for kind, manifest in emitted["bags"].items():
        for role in ("expert", "novice"):
            out[kind, role] = manifest.parent / bag_name(row[role], kind)
    return out


def test_a_folder_its_metadata_its_db3_and_a_ros1_bag_read_alike(one):
    src = _source(EXPERT, axis=one["axis"])
    folder = one["db3", "expert"]
    storage = next(folder.glob("*.db3"))
    logs = [
        read(p, src)
        for p in (
            folder,
            folder / "metadata.yaml",
            storage,
            one["ros1", "expert"],
            one["mcap2", "expert"],
        )
    ]
    assert reader_for("rosbag") is read
    for log in logs[1:]:
        for name in ("x1", "f1", "x2_hat"):
            assert np.array_equal(log[name].t, logs[0][name].t)
            assert np.array_equal(log[name].v, logs[0][name].v)
    t = logs[0]["x1"].t
    assert t.size > 100 * DURATION_S - 5 and (np.diff(t) > 0).all()
    assert abs(np.median(np.diff(t)) - 0.01) < 1e-3  # the emitted 100 Hz
    novice = read(one["ros1", "novice"], _source(NOVICE, "novice", one["axis"]))
    assert novice["x2"].v.size == novice["f2"].v.size > 100 * DURATION_S - 5
    # the bag's receive time as the time base: later than the stamps, by 0-25 ms
    received = read(folder, _source({**EXPERT, "time": {"record": "log_time"}}))
    lag = received["x1"].t - t
    assert lag.min() >= 0 and lag.max() <= 0.025 and lag.std() > 0.003


def _fails(path, doc, role="expert", axis="x"):
    with pytest.raises(InputError) as info:
        read(path, _source(doc, role, axis))
    return info.value.one_line()


def test_missing_topics_fields_and_joints(one):
    folder, axis = one["db3", "expert"], one["axis"]
    line = _fails(folder, {**EXPERT, "x1": {"topic": "/expert/pos", "field": "x"}}, axis=axis)
    assert str(folder) in line and "x1.topic: no messages on topic '/expert/pos'" in line
    assert "/expert/pose, /expert/remote_point, /expert/wrench" in line
    line = _fails(
        folder, {**EXPERT, "x1": {"topic": "/expert/pose", "field": "pose.positon.x"}}, axis=axis
    )
    assert "x1.field" in line and "'positon'" in line and "position, orientation" in line
    line = _fails(
        folder, {**EXPERT, "x1": {"topic": "/expert/pose", "field": "header.frame_id"}}, axis=axis
    )
    assert "is not numeric" in line and "'hman_base'" in line
    line = _fails(folder, {**EXPERT, "time": {"field": "header.frame_id"}}, axis=axis)
    assert "time.field" in line and "neither a number nor a time" in line
    novice = one["ros1", "novice"]
    line = _fails(
        novice,
        {**NOVICE, "x2": {"topic": "/novice/joint_states", "field": "position", "joint": "knee"}},
        "novice",
        axis,
    )
    assert str(novice) in line and "no joint 'knee'" in line and "axis_x, axis_y" in line
    line = _fails(
        novice,
        {**NOVICE, "x2": {"topic": "/novice/joint_states", "field": "position"}},
        "novice",
        axis,
    )
    assert "is not numeric (a sequence of 2 element(s))" in line


def test_damaged_and_unknown_files(one, tmp_path):
    folder = tmp_path / "bag"
    shutil.copytree(one["db3", "expert"], folder)
    storage = next(folder.glob("*.db3"))
    data = storage.read_bytes()
    for damaged in (data[: len(data) // 2], b"not a database" * 100):
        storage.write_bytes(damaged)
        line = _fails(folder, EXPERT)
        assert line.startswith(f"{storage}: not a readable rosbag2 bag"), line
    (tmp_path / "plain").mkdir()
    assert "not a rosbag2 folder" in _fails(tmp_path / "plain", EXPERT)
    fake = tmp_path / "x.bag"
    fake.write_bytes(b"time,x\n0,1\n")
    assert "not a ROS 1 bag" in _fails(fake, EXPERT)
    renamed = tmp_path / "ros1.log"
    shutil.copy(one["ros1", "expert"], renamed)
    assert "rename it to *.bag" in _fails(renamed, EXPERT)
    assert "no such file or folder" in _fails(tmp_path / "absent", EXPERT)
    ros1 = tmp_path / "cut.bag"
    ros1.write_bytes(one["ros1", "expert"].read_bytes()[:5000])
    assert "not a readable ROS 1 bag" in _fails(ros1, EXPERT)


def test_a_humble_db3_without_message_definitions(one, tmp_path):
    """rosbag2 before Iron stores no message definitions: the standard types are known."""
    folder = tmp_path / "humble"
    shutil.copytree(one["db3", "expert"], folder)
    storage = next(folder.glob("*.db3"))
    with sqlite3.connect(storage) as db:
        db.execute("DELETE FROM message_definitions")
    with pytest.raises(Exception, match="no type definitions"):  # really none left
        AnyReader([folder]).open()
    src = _source(EXPERT, axis=one["axis"])
    a, b = read(folder, src), read(one["db3", "expert"], src)
    assert np.array_equal(a["x1"].v, b["x1"].v) and np.array_equal(a["f1"].t, b["f1"].t)


def test_without_rosbags_the_install_line(one, monkeypatch):
    monkeypatch.setitem(sys.modules, "rosbags", None)  # import rosbags raises ImportError
    with pytest.raises(ConfigError) as info:
        read(one["db3", "expert"], _source(EXPERT))
    assert (
        str(info.value) == "reading ROS bags needs the rosbags library: pip install 'dsest[rosbag]'"
    )


def _custom_bag(path, stamps_s, kind="db3"):
    """A bag with a lab's own message type (not a standard one): its definition is in the
    bag only. ``lab_msgs/msg/Sample``: x, f and the packet stamp ``sent``."""
    from rosbags.rosbag1 import Writer as Writer1
    from rosbags.rosbag2 import Writer as Writer2
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC if kind == "ros1" else Stores.ROS2_HUMBLE)
    store.register(
        get_types_from_msg(
            "float64 x\nfloat64 f\nbuiltin_interfaces/Time sent\n", "lab_msgs/msg/Sample"
        )
    )
    Sample, Time = store.types["lab_msgs/msg/Sample"], store.types["builtin_interfaces/msg/Time"]
    serialize = store.serialize_ros1 if kind == "ros1" else store.serialize_cdr
    with Writer1(path) if kind == "ros1" else Writer2(path, version=8) as writer:
        connection = writer.add_connection("/lab/sample", "lab_msgs/msg/Sample", typestore=store)
        for i, t in enumerate(stamps_s):
            ns = int(round(t * 1e9))
            sent = ns - 80_000_000 - 1_000_000 * (i % 7)
            msg = Sample(x=0.001 * i, f=2.0 * i, sent=Time(sec=sent // 10**9, nanosec=sent % 10**9))
            writer.write(connection, ns, serialize(msg, "lab_msgs/msg/Sample"))
    return path


LAB = {
    "x1": {"topic": "/lab/sample", "field": "x"},
    "f1": {"topic": "/lab/sample", "field": "f"},
    "x2_hat": {"topic": "/lab/sample", "field": "x"},
    "x2_hat_sent": {"topic": "/lab/sample", "field": "sent"},
}


@pytest.mark.parametrize("kind", ["db3", "ros1"])
def test_a_custom_type_from_the_bags_own_definition(tmp_path, kind):
    t = 1_700_000_000.0 + np.arange(50) * 0.01
    bag = _custom_bag(tmp_path / ("lab.bag" if kind == "ros1" else "lab"), t, kind)
    log = read(bag, _source(LAB))
    assert np.allclose(log["x1"].t, t, rtol=0, atol=1e-6)  # the bag's time
    assert np.allclose(log["f1"].v, 2.0 * np.arange(50))
    age = log["x2_hat_sent"].t - log["x2_hat_sent"].v
    assert np.allclose(age, 0.080 + 0.001 * (np.arange(50) % 7), rtol=0, atol=1e-6)


def test_a_custom_type_without_its_definition(tmp_path):
    bag = _custom_bag(tmp_path / "lab", 1.0 + np.arange(5) * 0.01)
    with sqlite3.connect(next(bag.glob("*.db3"))) as db:
        db.execute("DELETE FROM message_definitions")
    with pytest.raises(InputError) as info:
        read(bag, _source(LAB))
    line = info.value.one_line()
    assert "topic '/lab/sample': message type 'lab_msgs/msg/Sample' is not defined" in line
    assert "not a standard ROS 2 Humble type" in line


def test_duplicate_stamps_name_the_message_in_bag_order(tmp_path):
    # sent = t - 80 ms - (i % 7) ms: the first two messages were sent at the same time
    bag = _custom_bag(tmp_path / "dup", [1.0, 1.001, 1.02, 1.03])
    line = _fails(bag, {**LAB, "time": {"field": "sent"}})
    assert str(bag) in line and "topic '/lab/sample': duplicate timestamp 0.92" in line
    assert "message 1 (bag order) and message 2 (bag order)" in line
