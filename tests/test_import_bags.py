"""``mfid import`` of ROS 1 bags, ROS 2 bags (sqlite3 and mcap storage) and MCAP files.

Each log is written here (``rosbags`` writers, ``mcap`` writers) from a synthetic smooth Panda
trajectory with ``tau = robot.inverse_dynamics(q, qd, qdd)``, published as ``/joint_states`` with
the two gripper fingers added and the names shuffled per message, a few gripper-only messages on the
same topic, and another topic.  Importing with ``--robot panda`` must give back the source dataset
(t, q, qd, tau) to TOL.  The command runs in-process (parser + ``cmd_import``) and, for the exit
status and the one-line message, through the ``mfid`` entry point in a subprocess (SHIM registers
the command when ``mfid.cli`` does not yet).
"""

from __future__ import annotations

import sys

import numpy as np
import pytest

import mfid
from mfid.io import Dataset, read_dataset
from mfid.io.importers import import_log
from test_import_cli import TOL, assert_same, one_line_error, panda_source, run_cli, run_import, run_main

pytest.importorskip("rosbags")
pytest.importorskip("mcap_ros2")
from rosbags.rosbag1 import Writer as Writer1  # noqa: E402
from rosbags.rosbag2 import StoragePlugin, Writer as Writer2  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

N = 120  # samples at 1 kHz
T0_NS = 1_700_000_000_123_000_000  # epoch of the first stamp [ns]
MSGTYPE = "sensor_msgs/msg/JointState"
FINGERS = ["panda_finger_joint2", "panda_finger_joint1"]


@pytest.fixture(scope="module")
def source():
    return panda_source(N)


def messages(ds: Dataset, seed: int = 0):
    """(stamp_ns, log_ns, names, position, velocity, effort) per message, fingers added, names shuffled
    per message; three gripper-only messages in between (skipped on import)."""
    rng = np.random.default_rng(seed)
    arm = list(mfid.load_robot("panda").joint_names)
    q, qd, tau = ds.q, ds.qd, ds.tau
    out = []
    for k, stamp in enumerate(T0_NS + np.round(ds.t * 1e9).astype(np.int64)):
        stamp = int(stamp)
        names = arm + FINGERS
        pos = np.append(q[k], [0.04, 0.039])
        vel = np.append(qd[k], [0.0, 0.001])
        eff = np.append(tau[k], [1.5, -1.5])
        order = rng.permutation(len(names))
        out.append((stamp, stamp + 50_000, [names[i] for i in order], pos[order], vel[order], eff[order]))
        if k in (3, 50, 51):
            out.append((stamp + 500_000, stamp + 550_000, FINGERS[::-1], np.array([0.04, 0.04]),
                        np.zeros(2), np.zeros(2)))
    return out


def _joint_state(ts, stamp, names, pos, vel, eff, ros1: bool):
    Header = ts.types["std_msgs/msg/Header"]
    Time = ts.types["builtin_interfaces/msg/Time"]
    JointState = ts.types[MSGTYPE]
    time = Time(sec=stamp // 1_000_000_000, nanosec=stamp % 1_000_000_000)
    header = Header(seq=0, stamp=time, frame_id="") if ros1 else Header(stamp=time, frame_id="")
    return JointState(header=header, name=list(names), position=pos, velocity=vel, effort=eff)


def write_bag(path, ds, ros1: bool = False, storage=StoragePlugin.SQLITE3):
    """A ROS 1 bag (``ros1``) or a ROS 2 bag folder (``storage``: sqlite3 or mcap) with rosbags' writers."""
    ts = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    serialize = ts.serialize_ros1 if ros1 else ts.serialize_cdr
    with (Writer1(path) if ros1 else Writer2(path, version=9, storage_plugin=storage)) as w:
        conn = w.add_connection("/joint_states", MSGTYPE, typestore=ts)
        other = w.add_connection("/rosout_count", "std_msgs/msg/Int32", typestore=ts)
        w.write(other, T0_NS, serialize(ts.types["std_msgs/msg/Int32"](data=1), "std_msgs/msg/Int32"))
        for stamp, log, *fields in messages(ds):
            w.write(conn, log, serialize(_joint_state(ts, stamp, *fields, ros1=ros1), MSGTYPE))
    return path


def write_mcap_ros2(path, ds):
    from mcap_ros2.writer import Writer

    msgdef = get_typestore(Stores.ROS2_HUMBLE).generate_msgdef(MSGTYPE, ros_version=2)[0]
    with open(path, "wb") as f:
        w = Writer(f)
        schema = w.register_msgdef("sensor_msgs/msg/JointState", msgdef)
        for stamp, log, names, pos, vel, eff in messages(ds):
            msg = {"header": {"stamp": {"sec": stamp // 1_000_000_000, "nanosec": stamp % 1_000_000_000},
                              "frame_id": ""},
                   "name": names, "position": pos.tolist(), "velocity": vel.tolist(), "effort": eff.tolist()}
            w.write_message("/joint_states", schema, msg, log_time=log, publish_time=log)
        w.finish()
    return path


def write_mcap_ros1(path, ds):
    """ROS 1 encoding in MCAP: raw mcap writer, messages serialised by rosbags."""
    from mcap.writer import Writer

    ts = get_typestore(Stores.ROS1_NOETIC)
    msgdef = ts.generate_msgdef(MSGTYPE)[0]
    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile="ros1")
        sid = w.register_schema("sensor_msgs/JointState", "ros1msg", msgdef.encode())
        cid = w.register_channel("/joint_states", "ros1", sid)
        for seq, (stamp, log, *fields) in enumerate(messages(ds)):
            data = bytes(ts.serialize_ros1(_joint_state(ts, stamp, *fields, ros1=True), MSGTYPE))
            w.add_message(cid, log_time=log, data=data, publish_time=log, sequence=seq)
        w.finish()
    return path


WRITERS = {
    "ros2-sqlite3": lambda d, ds: write_bag(d / "bag2", ds),
    "ros2-mcap-storage": lambda d, ds: write_bag(d / "bag2m", ds, storage=StoragePlugin.MCAP),
    "ros1": lambda d, ds: write_bag(d / "log.bag", ds, ros1=True),
    "mcap-ros2": lambda d, ds: write_mcap_ros2(d / "log.mcap", ds),
    "mcap-ros1": lambda d, ds: write_mcap_ros1(d / "log1.mcap", ds),
}


@pytest.mark.parametrize("kind", list(WRITERS))
def test_bag_imports_to_the_source_dataset(kind, source, tmp_path):
    bag = WRITERS[kind](tmp_path, source)
    out = tmp_path / "out.parquet"
    assert run_import([str(bag), "--robot", "panda", "--out", str(out)]) == 0
    ds = read_dataset(out)
    assert_same(ds, source)
    meta = ds.meta
    assert meta["source"] == "real" and meta["robot"] == "panda"
    assert meta["joint_names"] == list(mfid.load_robot("panda").joint_names)
    record = meta["import"]
    assert record["topic"] == "/joint_states" and record["files"] == [str(bag)]
    assert record["dropped_joints"] == sorted(FINGERS) and record["skipped_messages"] == 3
    assert record["time_origin_ns"] == T0_NS


def test_bag_through_the_entry_point_and_log_stamps(source, tmp_path):
    """Exit 0 through mfid.cli.main; --stamp log gives the recording times (50 us after the stamps)."""
    bag = write_mcap_ros2(tmp_path / "log.mcap", source)
    out = tmp_path / "out.csv"
    proc = run_cli([str(bag), "--robot", "panda", "--out", str(out)])
    assert proc.returncode == 0, proc.stderr
    assert f"wrote {out}: {N} samples of 7 joints" in proc.stdout
    assert_same(read_dataset(out), source)
    ds = import_log(bag, robot="panda", stamp="log")
    np.testing.assert_allclose(ds.t, source.t, rtol=0, atol=TOL)  # both offsets are the first message's
    assert ds.meta["import"]["time_origin_ns"] == T0_NS + 50_000


def test_several_bags_become_runs_with_string_labels(source, tmp_path):
    a = write_bag(tmp_path / "morning.bag", source, ros1=True)
    b = write_bag(tmp_path / "evening.bag", source.slice(0, 60), ros1=True)
    out = tmp_path / "runs.parquet"
    assert run_import([str(a), str(b), "--joints", ",".join(mfid.load_robot("panda").joint_names[::-1]),
                       "--out", str(out)]) == 0
    ds = read_dataset(out)
    assert ds.segments() == [(0, N), (N, N + 60)]
    assert list(ds.frame["trajectory"].unique()) == ["morning", "evening"]
    np.testing.assert_allclose(ds.q[:N], source.q[:, ::-1], rtol=0, atol=TOL)  # ordered as --joints
    np.testing.assert_allclose(ds.t[N:], source.t[:60], rtol=0, atol=TOL)


def test_joints_default_to_the_first_longest_message(source, tmp_path):
    """Without --joints/--robot all 9 joints of the first message are wanted, in its order; the
    gripper-only messages then lack the arm joints, which is an error telling how to select joints."""
    bag = write_bag(tmp_path / "log.bag", source, ros1=True)
    with pytest.raises(mfid.DatasetError, match=r"missing at message 4 .*panda_joint1.*check --joints / --robot"):
        import_log(bag)
    arm = list(mfid.load_robot("panda").joint_names)
    shuffled = [name for name in messages(source)[0][2] if name in arm]
    ds = import_log(bag, joints=shuffled)
    assert ds.meta["joint_names"] == shuffled and ds.meta["import"]["skipped_messages"] == 3
    np.testing.assert_allclose(ds.tau, source.tau[:, [arm.index(j) for j in shuffled]], rtol=0, atol=TOL)


BAD = [  # (argv after the bag, regex of the one-line message)
    (["--topic", "/nope"], r"no topic /nope; the file has /joint_states \(sensor_msgs/JointState\), "
                           r"/rosout_count \(std_msgs/Int32\)"),
    (["--topic", "/rosout_count"], r"carries std_msgs/Int32; expected sensor_msgs/JointState"),
    (["--joints", "panda_joint1,elbow"], r"joint name\(s\) missing.*: elbow"),
    (["--map", "a=q_1"], r"applies to tables only"),
    (["--angle-unit", "grad"], r"unknown angle unit 'grad'; expected one of rad, deg"),
    (["--stamp", "arrival"], r"unknown stamp 'arrival'"),
    (["--robot", "nosuch"], r"nosuch"),
    (["--robot", "panda", "--joints", "panda_joint1"], r"give joints or robot, not both"),
]


@pytest.mark.parametrize("case", range(len(BAD)))
def test_bad_bag_input_exits_2_with_one_line(case, source, tmp_path, capsys):
    bag = str(write_bag(tmp_path / "log.bag", source, ros1=True))
    argv, pattern = BAD[case]
    assert run_main([bag, *argv, "--out", str(tmp_path / "x.csv")]) == 2
    one_line_error(capsys.readouterr().err, pattern)
    assert not (tmp_path / "x.csv").exists()


def test_unknown_topic_exits_2_through_the_process(source, tmp_path):
    bag = str(write_bag(tmp_path / "bag", source))
    proc = run_cli([bag, "--topic", "/nope", "--out", str(tmp_path / "x.csv")])
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    one_line_error(proc.stderr, BAD[0][1])


def test_messages_missing_some_joints_or_empty_effort(source, tmp_path):
    ts = get_typestore(Stores.ROS2_HUMBLE)
    arm = list(mfid.load_robot("panda").joint_names)
    path = tmp_path / "partial"
    with Writer2(path, version=9) as w:
        conn = w.add_connection("/joint_states", MSGTYPE, typestore=ts)
        for k, names in enumerate([arm, arm[:6]]):
            msg = _joint_state(ts, T0_NS + k, names, np.zeros(len(names)), np.zeros(len(names)),
                               np.zeros(len(names) if k == 0 else 0), ros1=False)
            w.write(conn, T0_NS + k, ts.serialize_cdr(msg, MSGTYPE))
    with pytest.raises(mfid.DatasetError, match=r"missing at message 1 .*: panda_joint7"):
        import_log(path, robot="panda")
    with pytest.raises(mfid.DatasetError, match=r"ragged lists: effort has 0 value\(s\) at message 1"):
        import_log(path, joints=arm[:6])


def test_repeated_header_stamps_point_to_log_stamps(tmp_path):
    ts = get_typestore(Stores.ROS2_HUMBLE)
    path = tmp_path / "repeat"
    with Writer2(path, version=9) as w:
        conn = w.add_connection("/joint_states", MSGTYPE, typestore=ts)
        for k, stamp in enumerate([T0_NS, T0_NS + 1000, T0_NS + 1000]):
            msg = _joint_state(ts, stamp, ["a"], np.zeros(1), np.zeros(1), np.zeros(1), ros1=False)
            w.write(conn, T0_NS + 10 * k, ts.serialize_cdr(msg, MSGTYPE))
    with pytest.raises(mfid.DatasetError, match=r"header stamps on /joint_states are not strictly increasing "
                                                r"at message 2 .* try --stamp log"):
        import_log(path)
    np.testing.assert_array_equal(import_log(path, stamp="log").t, [0.0, 1e-8, 2e-8])


@pytest.mark.parametrize("name, content", [("junk.bag", b"#ROSBAG V2.0\nnot a bag"), ("junk.mcap", b"\x89MCAP0\r\n"),
                                           ("empty.bag", b"")])
def test_unreadable_bags_are_one_line_errors(name, content, tmp_path):
    path = tmp_path / name
    path.write_bytes(content)
    with pytest.raises(mfid.DatasetError, match=rf"{name}: cannot read this (rosbag1|MCAP) file \(.+\)"):
        import_log(path)


def test_missing_optional_packages_say_how_to_install(source, tmp_path, monkeypatch):
    bag = write_bag(tmp_path / "log.bag", source, ros1=True)
    mcap_file = write_mcap_ros2(tmp_path / "log.mcap", source)
    monkeypatch.setitem(sys.modules, "rosbags.highlevel", None)  # import fails as if not installed
    monkeypatch.setitem(sys.modules, "mcap_ros1.decoder", None)
    with pytest.raises(mfid.DatasetError, match=r"needs the package rosbags; .*pip install 'mfid\[ros\]'"):
        import_log(bag)
    with pytest.raises(mfid.DatasetError, match=r"needs the packages mcap, .*pip install 'mfid\[ros\]'"):
        import_log(mcap_file)


def test_mcap_without_summary_channels_is_scanned(tmp_path):
    """A streamed MCAP file whose summary repeats no channels: the topics come from the records."""
    from mcap.writer import IndexType, Writer

    ts = get_typestore(Stores.ROS2_HUMBLE)
    path = tmp_path / "streamed.mcap"
    with open(path, "wb") as f:
        w = Writer(f, repeat_channels=False, repeat_schemas=False, use_statistics=False,
                   index_types=IndexType.NONE, use_summary_offsets=False)
        w.start(profile="ros2")
        sid = w.register_schema(MSGTYPE, "ros2msg", ts.generate_msgdef(MSGTYPE, ros_version=2)[0].encode())
        cid = w.register_channel("/joint_states", "cdr", sid)
        for k in range(5):
            msg = _joint_state(ts, T0_NS + 1000 * k, ["a"], np.full(1, 0.1 * k), np.zeros(1), np.ones(1), ros1=False)
            w.add_message(cid, log_time=T0_NS + k, data=bytes(ts.serialize_cdr(msg, MSGTYPE)), publish_time=0)
        w.finish()
    ds = import_log(path)
    np.testing.assert_array_equal(ds.q[:, 0], 0.1 * np.arange(5))
    np.testing.assert_array_equal(ds.t, 1e-6 * np.arange(5))
    with pytest.raises(mfid.DatasetError, match=r"no topic /tf; the file has /joint_states"):
        import_log(path, topic="/tf")
