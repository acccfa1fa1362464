"""Recorded Baxter pick-and-place logs (issue 15): ROS 1 bags with the wrist wrench
(geometry_msgs/WrenchStamped) and the end point's state (baxter_core_msgs/EndpointState,
a type no ROS 2 package defines: read from the definition the bag stores), one bag per
execution in success/ and failed/ folders, loaded by `dataset=recorded` through the
documented example config (docs/examples/experiment/baxter_kitting_bags.yaml) with no
code; a field path that is not in the message, and a type defined nowhere, are named."""
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from omegaconf import OmegaConf

from plugins.datasets.importers import BadFile
from framework.registry import load_plugins
from plugins.datasets import importers as imp

REPO = Path(__file__).resolve().parents[1]
EXAMPLE = REPO / "docs" / "examples" / "experiment" / "baxter_kitting_bags.yaml"
ENDPOINT_STATE = """std_msgs/Header header
geometry_msgs/Pose pose
geometry_msgs/Twist twist
geometry_msgs/Wrench wrench
"""
ENDPOINT = "/robot/limb/right/endpoint_state"
WRIST = "/robotiq_ft_wrench"


def _typestore(ros1: bool = True):
    from rosbags.typesys import Stores, get_typestore, get_types_from_msg

    ts = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    ts.register(get_types_from_msg(ENDPOINT_STATE, "baxter_core_msgs/msg/EndpointState"))
    return ts


def write_baxter_bag(path: Path, seed: int, n: int = 60, rate: float = 100.0, push: bool = False) -> dict:
    """A ROS 1 bag of ``n`` samples at ``rate`` Hz: EndpointState (pose, twist, wrench)
    and the wrist WrenchStamped; ``push``: a 15 N bump on the wrist force midway."""
    from rosbags.rosbag1 import Writer

    ts = _typestore()
    T = ts.types
    Vec, Point, Quat = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Point"], T["geometry_msgs/msg/Quaternion"]
    Time, Header = T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"]
    Pose, Twist, Wrench = T["geometry_msgs/msg/Pose"], T["geometry_msgs/msg/Twist"], T["geometry_msgs/msg/Wrench"]
    ES, WS = T["baxter_core_msgs/msg/EndpointState"], T["geometry_msgs/msg/WrenchStamped"]
    rng = np.random.default_rng(seed)
    path.parent.mkdir(parents=True, exist_ok=True)
    truth = {"twist": [], "pose": [], "ft": []}
    base = 1_700_000_000 * 10**9
    with Writer(path) as w:
        ce = w.add_connection(ENDPOINT, ES.__msgtype__, typestore=ts)
        cw = w.add_connection(WRIST, WS.__msgtype__, typestore=ts)
        for i in range(n):
            t_ns = base + int(round(i / rate * 1e9))
            hdr = Header(seq=i, stamp=Time(sec=t_ns // 10**9, nanosec=t_ns % 10**9), frame_id="base")
            x = i / rate
            v = [0.1 * np.cos(x), 0.05, -0.02, 0.0, 0.1 * x, 0.0] + rng.normal(0, 1e-3, 6)
            pose = [0.6 + 0.1 * np.sin(x), -0.2, 0.1, 0.0, 1.0, 0.0, 0.0]
            f = [0.5, -0.3, -4.0 - (15.0 if push and n // 3 <= i < n // 2 else 0.0), 0.01, 0.02, 0.0] + rng.normal(0, .05, 6)
            es = ES(header=hdr, pose=Pose(position=Point(x=pose[0], y=pose[1], z=pose[2]),
                                          orientation=Quat(x=pose[3], y=pose[4], z=pose[5], w=pose[6])),
                    twist=Twist(linear=Vec(x=v[0], y=v[1], z=v[2]), angular=Vec(x=v[3], y=v[4], z=v[5])),
                    wrench=Wrench(force=Vec(x=0.0, y=0.0, z=0.0), torque=Vec(x=0.0, y=0.0, z=0.0)))
            ws = WS(header=hdr, wrench=Wrench(force=Vec(x=f[0], y=f[1], z=f[2]), torque=Vec(x=f[3], y=f[4], z=f[5])))
            w.write(ce, t_ns, ts.serialize_ros1(es, ES.__msgtype__))
            w.write(cw, t_ns, ts.serialize_ros1(ws, WS.__msgtype__))
            truth["twist"].append(v), truth["pose"].append(pose), truth["ft"].append(f)
    return {k: np.array(v) for k, v in truth.items()}


def _example_dataset(path: Path):
    node = OmegaConf.to_container(OmegaConf.load(EXAMPLE), resolve=True)["dataset"]
    node.pop("_target_", None)
    node["path"] = str(path)
    return load_plugins()["dataset"]["recorded"].cls(**node).validate()


def test_the_example_config_reads_baxter_bags_in_success_and_failed_folders(tmp_path):
    truth = write_baxter_bag(tmp_path / "success" / "run_01.bag", 0)
    write_baxter_bag(tmp_path / "success" / "run_02.bag", 1)
    write_baxter_bag(tmp_path / "failed" / "run_03.bag", 2, push=True)
    trials = sorted(_example_dataset(tmp_path).load(), key=lambda tr: tr.meta.get("source", tr.meta.get("trial", "")))
    assert sorted(tr.label for tr in trials) == ["failure", "success", "success"]
    tr = next(t for t in trials if t.label == "success" and "run_01" in str(t.meta))
    assert {"pose_B_E", "twist_B", "ft_E"} <= set(tr.signals)
    assert np.allclose(tr["twist_B"], truth["twist"][: len(tr)], atol=1e-9)
    assert np.allclose(tr["ft_E"], truth["ft"][: len(tr)], atol=1e-9)
    assert np.allclose(tr["pose_B_E"][:, :3], truth["pose"][: len(tr), :3])
    assert np.allclose(np.abs(tr["pose_B_E"][:, 4]), 1.0)
    # the kitting feature the example selects reads them
    node = OmegaConf.to_container(OmegaConf.load(EXAMPLE), resolve=True)["feature"]
    f = load_plugins()["feature"]["kitting_multimodal"].cls(**node).validate()
    x = f.transform(tr)
    assert x.values.shape == (len(tr), len(f.columns)) and "|f|" in x.columns and "|v|" in x.columns


def test_field_paths_and_undefined_types_are_named(tmp_path):
    write_baxter_bag(tmp_path / "a.bag", 0, n=20)
    rec = imp.read_rosbag(tmp_path / "a.bag", {ENDPOINT: {"v": "twist.linear", "wz": "twist.angular.z",
                                                          "p": "pose.position"}}, "header", 0.25)
    assert rec.signals["v"].shape == (20, 3) and rec.signals["wz"].shape == (20, 1) and rec.signals["p"].shape == (20, 3)
    with pytest.raises(BadFile, match=r"topic /robot/limb/right/endpoint_state \(EndpointState\): no field 'twst' "
                                      r"in 'twst' \(fields there: header, pose, twist, wrench\)"):
        imp.read_rosbag(tmp_path / "a.bag", {ENDPOINT: {"v": "twst"}}, "header", 0.25)
    with pytest.raises(BadFile, match="is a baxter_core_msgs/msg/EndpointState; supported by name"):
        imp.read_rosbag(tmp_path / "a.bag", {ENDPOINT: "twist_B"}, "header", 0.25)
    # ROS 2 bags: a message that does not deserialise is named; a type whose definition
    # the bag lacks (its message_definitions emptied) and no known package has is named
    import sqlite3

    from rosbags.rosbag2 import Writer

    ts = _typestore(ros1=False)
    T = ts.types
    V = T["geometry_msgs/msg/Vector3"]
    for name, drop in (("garbled", False), ("undefined", True)):
        bag2 = tmp_path / name
        with Writer(bag2, version=9) as w:
            c = w.add_connection(ENDPOINT, "baxter_core_msgs/msg/EndpointState", typestore=ts)
            msg = T["baxter_core_msgs/msg/EndpointState"](
                header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=1, nanosec=0), frame_id="b"),
                pose=T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=0.0, y=0.0, z=0.0),
                                                 orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0,
                                                                                               w=1.0)),
                twist=T["geometry_msgs/msg/Twist"](linear=V(x=0.0, y=0.0, z=0.0), angular=V(x=0.0, y=0.0, z=0.0)),
                wrench=T["geometry_msgs/msg/Wrench"](force=V(x=0.0, y=0.0, z=0.0), torque=V(x=0.0, y=0.0, z=0.0)))
            w.write(c, 1, b"\x00" * 8 if not drop else ts.serialize_cdr(msg, c.msgtype))
        if drop:
            db = sqlite3.connect(bag2 / f"{name}.db3")
            db.execute("DELETE FROM message_definitions")
            db.commit()
            db.close()
    with pytest.raises(BadFile, match=r"topic /robot/limb/right/endpoint_state: message 0 does not deserialise"):
        imp.read_rosbag(tmp_path / "garbled", {ENDPOINT: {"v": "twist"}}, "receive", None)
    with pytest.raises(BadFile, match=r"topic /robot/limb/right/endpoint_state: message type "
                                      r"baxter_core_msgs/msg/EndpointState is defined neither in the bag nor"):
        imp.read_rosbag(tmp_path / "undefined", {ENDPOINT: {"v": "twist"}}, "receive", None)


def test_the_example_runs_from_the_command_line(tmp_path):
    for i in range(3):
        write_baxter_bag(tmp_path / "logs" / "success" / f"s{i}.bag", i, n=120)
    for i in range(2):
        write_baxter_bag(tmp_path / "logs" / "failed" / f"f{i}.bag", 10 + i, n=120, push=True)
    r = subprocess.run([sys.executable, "-m", "framework", f"--config-dir={EXAMPLE.parent.parent}",
                        "experiment=baxter_kitting_bags", f"dataset.path={tmp_path / 'logs'}", "detector=ocsvm",
                        "protocol.train.success=2",
                        "figures=false"], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "read 5 trials" in r.stdout and "feature=kitting_multimodal detector=ocsvm" in r.stdout
    assert "trials      train 2 (2 success); test 3 (2 failure, 1 success)" in r.stdout


def test_config_dirs_from_hydra_flags(tmp_path):
    from framework.cli import config_dirs

    assert config_dirs(["--config-dir", "a", "x=1", "-cd=b", "--config-dir=c"]) == [Path("a"), Path("b"), Path("c")]
    r = subprocess.run([sys.executable, "-m", "framework", f"--config-dir={tmp_path / 'nope'}", "experiment=smoke"],
                       cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and r.stderr.strip().splitlines()[-1].endswith("is not a folder")
