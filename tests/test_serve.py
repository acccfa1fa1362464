"""The monitor service (framework.serve) and its client (framework.client) on loopback:
alarms over the socket equal batch alarms (TPEM and a window baseline, synthetic and
recorded trials, replay through the service), faults (a client that vanishes, one that
resumes, the service killed and restarted, a subscriber that never reads), bad input
answered with errors while other streams go on, and CURVE authentication. The load
figures are a benchmark: benchmarks/bench_serve.py."""
from __future__ import annotations

import contextlib
import csv
import json
import os
import signal
import socket
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import zmq

from framework import models as saved
from framework import replay, serve, wire
from framework.client import MonitorClient, Refused, RemoteInvalidInput, ServiceError, ServiceRestarted
from framework.errors import ConfigError, InvalidInput
from framework.interfaces import FeatureSeq
from framework.serve import Served, Service
from framework.testing import synthetic_sequences
from plugins.datasets.recorded import Recorded
from plugins.detectors.ocsvm import OCSVMDetector
from plugins.detectors.tpem import TPEM
from plugins.features.signals import Signals
from test_recorded import LABELS, table_dataset

REPO = Path(__file__).resolve().parent.parent


# ---------------------------------------------------------------------------------------
# fitted models and a service in a thread
# ---------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def simulated():
    """TPEM and a window baseline fitted on synthetic skill-frame sequences; test
    sequences with and without an anomaly."""
    train = synthetic_sequences(10, seed=1)
    dets = {"tpem": TPEM(k=4.0, l=5).fit(train), "ocsvm": OCSVMDetector().fit(train)}
    test = synthetic_sequences(2, seed=2) + synthetic_sequences(2, seed=3, anomaly=True)
    return None, dets, test


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """The same detectors fitted on recorded CSV tables read by the `recorded` dataset
    through the `signals` feature; the test trials are other recorded tables."""
    root = tmp_path_factory.mktemp("recorded")
    table_dataset(root / "train", 8, 0, pose=True)
    table_dataset(root / "test", 2, 3, pose=True)
    feature = Signals(signals=("pose_B_E", "wrench_B"), period=0.01)
    train = [feature.transform(tr) for tr in Recorded(path=str(root / "train"), label_map=LABELS).load()]
    dets = {"tpem": TPEM(k=6.0, l=3).fit(train),
            "ocsvm": OCSVMDetector(period=0.02, window=5).fit(train)}
    trials = Recorded(path=str(root / "test"), label_map=LABELS).load()
    return feature, dets, trials


@contextlib.contextmanager
def running(models: dict, out: Path, **kw):
    """A Service on a free loopback port, serving in a thread until the block ends."""
    lines: list[str] = []
    svc = Service(models, bind=kw.pop("bind", "tcp://127.0.0.1:*"), out=out, log=lines.append, **kw).start()
    svc.lines = lines
    th = threading.Thread(target=svc.serve, daemon=True)
    th.start()
    try:
        yield svc
    finally:
        svc.stop_requested = True
        th.join(10)
        svc.stop()


def stream(client: MonitorClient, x: FeatureSeq) -> tuple[np.ndarray, list[list[str]]]:
    """Every row of ``x`` through ``client.update``: (alarms, channels over threshold per alarm)."""
    alarms, over = [], []
    for t, row in zip(x.t, x.values):
        a = client.update(float(t), row)
        alarms.append(a)
        if a:
            over.append(list(client.over))
    return np.array(alarms, bool), over


def in_process(det, x: FeatureSeq) -> list[list[str]]:
    """The channels over threshold at every alarm of the in-process monitor."""
    mon = det.monitor()
    scores = replay.watch_scores(mon)
    names = det.channel_names()
    out = []
    for t, row in zip(x.t, x.values):
        if mon.update(float(t), row):
            out.append([names[i] for i in np.flatnonzero(np.asarray(scores[0]) > det.threshold)])
    return out


def alarm_rows(out: Path, sid: int) -> list[dict]:
    path = out / "streams" / f"{sid}.alarms.csv"
    return list(csv.DictReader(path.open())) if path.exists() else []


def summary(out: Path, sid: int) -> dict:
    return json.loads((out / "streams" / f"{sid}.json").read_text())


def wait_for(cond, timeout: float = 5.0, what: str = "condition"):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        value = cond()
        if value:
            return value
        time.sleep(0.02)
    raise AssertionError(f"{what} not met within {timeout} s")


# ---------------------------------------------------------------------------------------
# 1. identity
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["tpem", "ocsvm"])
@pytest.mark.parametrize("data", ["simulated", "recorded"])
def test_alarms_over_the_socket_equal_batch_alarms(request, tmp_path, data, name):
    feature, dets, items = request.getfixturevalue(data)
    det = dets[name]
    seqs = [feature.transform(tr) for tr in items] if feature is not None else items
    alarmed = quiet = 0
    with running({"run": Served("run", feature, det)}, tmp_path) as svc:
        for x in seqs:
            with MonitorClient(svc.address) as client:
                info = client.open(robot="r1")
                assert info["columns"] == list(x.columns) and info["detector"] in ("TPEM", "OCSVMDetector", name)
                got, over = stream(client, x)
                done = client.close()
            batch = det.alarm(x)
            assert np.array_equal(got, batch), (data, name)
            assert over == in_process(det, x)  # the channels each alarm reply names
            rows = alarm_rows(tmp_path, info["stream"])
            assert [int(r["seq"]) for r in rows] == np.flatnonzero(batch).tolist()
            assert [float(r["t"]) for r in rows] == [float(t) for t in x.t[batch]]
            assert done["samples"] == len(x) and done["alarm_samples"] == int(batch.sum()) and done["refused"] == 0
            alarmed += int(batch.sum())
            quiet += int((~batch).sum())
    assert alarmed > 20 and quiet > 20  # both answers were compared, many times


def test_replay_through_the_service_equals_the_in_process_replay(recorded, tmp_path):
    feature, dets, trials = recorded
    det = dets["tpem"]
    with running({"run": Served("run", feature, det)}, tmp_path) as svc:
        for trial in trials:
            lines_local, lines_remote = [], []
            local = replay.replay(feature, det, trial, emit=lines_local.append)
            with MonitorClient(svc.address) as client:
                client.open(run_id="run")
                remote = replay.replay(feature, det, trial, emit=lines_remote.append, client=client)
            assert np.array_equal(local.alarms, remote.alarms) and local.onsets == remote.onsets
            assert lines_local == lines_remote  # the same ALARM lines, channels included


def test_phases_stream_through_the_service(tmp_path):
    """align=phases: the PHASE message is Monitor.enter_phase; alarms equal batch scoring
    with meta['phases']."""
    def with_phases(seqs):
        for x in seqs:
            x.meta["phases"] = [["approach", 0.0], ["press", round(float(x.t[len(x) // 3]), 6)]]
        return seqs

    det = TPEM(k=4.0, l=5, align="phases").fit(with_phases(synthetic_sequences(8, seed=1)))
    test = with_phases(synthetic_sequences(1, seed=2) + synthetic_sequences(1, seed=3, anomaly=True))
    with running({"run": Served("run", None, det)}, tmp_path) as svc:
        for x in test:
            with MonitorClient(svc.address) as client:
                client.open()
                got, phases = [], list(x.meta["phases"])
                for t, row in zip(x.t, x.values):
                    while phases and phases[0][1] <= t:
                        name, start = phases.pop(0)
                        client.enter_phase(name, start)
                    got.append(client.update(float(t), row))
                assert client.close()["phases"] == 2
            assert np.array_equal(np.array(got), det.alarm(x))
        with MonitorClient(svc.address) as client:
            client.open()
            with pytest.raises(ServiceError, match=r"bad_phase.*'lift' is not one of the fitted \['approach', 'press'\]"):
                client.enter_phase("lift", 0.0)
            with pytest.raises(RemoteInvalidInput, match="needs enter_phase"):
                client.update(0.0, test[0].values[0])


# ---------------------------------------------------------------------------------------
# 3. faults
# ---------------------------------------------------------------------------------------
def test_a_vanished_client_times_out_and_its_results_are_written(simulated, tmp_path):
    _, dets, test = simulated
    det, x = dets["tpem"], test[2]  # an anomalous sequence
    n = len(x) * 3 // 4
    with running({"run": Served("run", None, det)}, tmp_path, timeout=0.3) as svc:
        client = MonitorClient(svc.address)
        sid = client.open(robot="gone")["stream"]
        for t, row in zip(x.t[:n], x.values[:n]):
            client.update(float(t), row)
        client.disconnect()  # no CLOSE: the process died
        s = wait_for(lambda: summary(tmp_path, sid)["status"] == "timed_out" and summary(tmp_path, sid), 5,
                     "the stream timed out")
        assert "no message for 0.3 s" in s["reason"] and s["samples"] == n and s["closed"]
        batch = det.alarm(x)[:n]
        assert batch.any() and [int(r["seq"]) for r in alarm_rows(tmp_path, sid)] == np.flatnonzero(batch).tolist()
        wait_for(lambda: (tmp_path / "streams.csv").exists(), 5, "the table of streams")
        table = list(csv.DictReader((tmp_path / "streams.csv").open()))
        assert [(r["stream"], r["status"], r["robot"]) for r in table] == [(str(sid), "timed_out", "gone")]
        # the stream is gone: a late sample is answered, not dropped
        late = MonitorClient(svc.address)
        with pytest.raises(ServiceError, match=rf"closed_stream.*stream {sid} was closed \(timed_out"):
            late.open(resume=sid)
        late.disconnect()


class _Losing:
    """A socket whose sends after the first ``keep`` are lost (a connection breaking)."""

    def __init__(self, sock, keep: int):
        self._sock, self._keep = sock, keep

    def send(self, msg, *args):
        if self._keep > 0:
            self._keep -= 1
            return self._sock.send(msg, *args)
        return None

    def __getattr__(self, name):
        return getattr(self._sock, name)


def test_a_client_reconnects_and_resumes_by_sequence_number(simulated, tmp_path):
    _, dets, test = simulated
    det, x = dets["tpem"], test[3]
    batch = det.alarm(x)
    got = np.zeros(len(x), bool)
    with running({"run": Served("run", None, det)}, tmp_path, timeout=5) as svc:
        a = MonitorClient(svc.address)
        sid = a.open(robot="r")["stream"]
        for i in range(60):
            got[i] = a.update(float(x.t[i]), x.values[i])
        for i in range(60, 70):  # sent, never answered to this socket: it dies now
            a.send(float(x.t[i]), x.values[i])
        a.disconnect()
        # a new process takes the stream up where the service stands
        b = MonitorClient(svc.address)
        info = b.open(resume=sid)
        nxt = info["next_seq"]
        assert 60 <= nxt <= 70 and info["stream"] == sid
        for i in range(nxt, 110):
            got[i] = b.update(float(x.t[i]), x.values[i])
        # the same client reconnects after its socket broke: its unanswered samples go again.
        # The last seven never leave the broken socket, so the service stands before them.
        b.sock = _Losing(b.sock, keep=3)
        for i in range(110, 120):
            b.send(float(x.t[i]), x.values[i])
        nxt = b.reconnect()
        assert 110 <= nxt <= 113 and b.seq == 120
        while b._pending:
            kind, flags, seq, t, _ = b.receive()
            assert kind == wire.OK
            got[seq] = bool(flags & wire.FLAG_ALARM)
        for i in range(120, len(x)):
            got[i] = b.update(float(x.t[i]), x.values[i])
        done = b.close()
        b.disconnect()
    assert done["samples"] == len(x) and done["resumes"] == 2
    rows = alarm_rows(tmp_path, sid)
    assert [int(r["seq"]) for r in rows] == np.flatnonzero(batch).tolist()  # nothing lost, nothing twice
    answered = np.r_[0:60, 70:110, 120:len(x)]  # the others were answered to the dead sockets, if processed there
    assert np.array_equal(got[answered], batch[answered])
    # a message of a dead socket that arrived after the resume is refused (fenced), and recorded
    path = tmp_path / "streams" / f"{sid}.errors.csv"
    errors = list(csv.DictReader(path.open())) if path.exists() else []
    assert done["refused"] == len(errors) and all(e["code"] == "superseded" for e in errors)


SERVER_SCRIPT = """
import sys
from framework.serve import Service, Served, run_until_signalled
from framework.testing import synthetic_sequences
from plugins.detectors.tpem import TPEM

det = TPEM(k=4.0, l=5).fit(synthetic_sequences(10, seed=1))
svc = Service({"run": Served("run", None, det)}, bind=sys.argv[1], out=sys.argv[2], checkpoint=0.05, timeout=30).start()
print("ready", flush=True)
run_until_signalled(svc)
"""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _start(args, cwd, env=None) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, *args], cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env={**os.environ, **(env or {})})


def test_the_service_killed_and_restarted(simulated, tmp_path):
    """kill -9 mid-stream: what was written is whole (a checkpoint); the restarted service
    marks the stream lost and tells its client so; new streams get new ids."""
    _, dets, test = simulated
    x, det = test[2], dets["tpem"]
    script = tmp_path / "server.py"
    script.write_text(SERVER_SCRIPT)
    addr, out = f"tcp://127.0.0.1:{_free_port()}", tmp_path / "results"
    env = {"PYTHONPATH": str(REPO)}
    first = _start([str(script), addr, str(out)], tmp_path, env)
    try:
        assert first.stdout.readline().strip() == "ready", first.stderr.read()
        client = MonitorClient(addr, timeout=5)
        sid = client.open(robot="r")["stream"]
        for i in range(120):
            client.update(float(x.t[i]), x.values[i])
        wait_for(lambda: summary(out, sid)["samples"] == 120, 5, "a checkpoint")
    finally:
        first.kill()
        first.wait()
    s = summary(out, sid)  # whole JSON, status open: the service died
    assert s["status"] == "open" and s["last_seq"] == 119
    batch = det.alarm(x)[:120]
    assert [int(r["seq"]) for r in alarm_rows(out, sid)] == np.flatnonzero(batch).tolist() and batch.any()
    second = _start([str(script), addr, str(out)], tmp_path, env)
    try:
        assert second.stdout.readline().strip() == "ready", second.stderr.read()
        with pytest.raises(ServiceRestarted, match=rf"stream {sid} was open when the service stopped; the service "
                                                   r"restarted at .*results up to seq 119"):
            client.update(float(x.t[120]), x.values[120])  # the same socket: ZeroMQ reconnected it
        s = summary(out, sid)
        assert s["status"] == "lost" and "restarted" in s["reason"] and s["alarm_samples"] == int(batch.sum())
        assert client.open()["stream"] == sid + 1
        client.update(float(x.t[0]), x.values[0])
    finally:
        second.send_signal(signal.SIGTERM)
        second.wait(10)
        client.disconnect()
    assert summary(out, sid + 1)["status"] == "stopped"  # closed by the service's shutdown
    table = {r["stream"]: r["status"] for r in csv.DictReader((out / "streams.csv").open())}
    assert table == {str(sid): "lost", str(sid + 1): "stopped"}


def test_a_slow_or_absent_alarm_subscriber_never_blocks_intake(simulated, tmp_path):
    _, dets, test = simulated
    det = dets["tpem"]
    x = test[0]
    n = 1000
    x = FeatureSeq(np.arange(n) * 0.001, np.tile(x.values[:1], (n, 1)) + np.r_[np.zeros(12), 50.0],
                   x.columns, quaternions=(3,))  # a torque 50 N m off: every sample from the 5th alarms
    batch = det.alarm(x)
    assert batch.sum() == n - 4
    with running({"run": Served("run", None, det)}, tmp_path, pub="tcp://127.0.0.1:*", pub_hwm=10,
                 pub_sndbuf=4096) as svc:
        with MonitorClient(svc.address) as client:  # no subscriber at all
            client.open()
            assert np.array_equal(stream(client, _head(x, 200))[0], batch[:200])
        ctx = zmq.Context.instance()
        sub = ctx.socket(zmq.SUB)  # subscribes, then never reads
        sub.setsockopt(zmq.RCVHWM, 10)
        sub.setsockopt(zmq.RCVBUF, 4096)
        sub.setsockopt(zmq.SUBSCRIBE, wire.ALARM_TOPIC)
        sub.connect(svc.pub_bound)
        time.sleep(0.3)  # the subscription reaches the service
        with MonitorClient(svc.address, timeout=2) as client:
            sid = client.open()["stream"]
            assert np.array_equal(stream(client, x)[0], batch)  # every reply came: intake never waited
        received = []
        while sub.poll(200):
            topic, msg = sub.recv_multipart()
            received.append(wire.unpack(msg))
        sub.close(0)
    assert all(r[1] == wire.ALARM and r[3] == sid for r in received)
    print(f"the subscriber that never read got {len(received)} of {n - 4} alarms")
    assert 0 < len(received) < n - 4  # it got some; the rest were dropped at the high-water mark
    assert len(alarm_rows(tmp_path, sid)) == n - 4  # the results keep every alarm


def _head(x: FeatureSeq, n: int) -> FeatureSeq:
    return FeatureSeq(x.t[:n], x.values[:n], x.columns, quaternions=x.quaternions)


# ---------------------------------------------------------------------------------------
# 4. bad input
# ---------------------------------------------------------------------------------------
def test_bad_messages_are_answered_with_errors_and_other_streams_go_on(simulated, tmp_path):
    _, dets, test = simulated
    det, good = dets["tpem"], test[3]
    batch = det.alarm(good)
    ctx = zmq.Context.instance()
    with running({"run": Served("run", None, det)}, tmp_path, max_message=4096) as svc:
        other = MonitorClient(svc.address)
        other.open(robot="other")
        raw = ctx.socket(zmq.DEALER)
        raw.setsockopt(zmq.LINGER, 0)
        raw.connect(svc.address)

        def ask(msg: bytes):
            raw.send(msg)
            assert raw.poll(3000), "no reply: the message was dropped"
            kind, _, sid, seq, t, body = wire.unpack(raw.recv())[1:]
            return kind, sid, seq, wire.json_body(body) if kind in (wire.ERROR, wire.OPENED) else bytes(body)

        kind, sid, _, opened = ask(wire.pack_json(wire.OPEN, {"robot": "bad"}))
        assert kind == wire.OPENED
        row = good.values[0]

        def sample(seq, t, values, stream=None):
            return wire.pack(wire.SAMPLE, sid if stream is None else stream, seq, t, np.asarray(values, "<f8").tobytes())

        cases = [  # (message, code, words of the message, recorded with the stream (True) or the service's)
            (b"\x01\x02\x00", "truncated", "message of 3 bytes is shorter than the 24-byte header", False),
            (sample(0, 0.0, row)[:-5], "truncated", "sample body of 99 bytes is not a whole number of float64", True),
            (sample(1, 0.0, np.zeros(600)), "oversized", "message of 4824 bytes is larger than max_message=4096", True),
            (sample(2, 0.0, row[:-1]), "invalid_input", "expected 13 values, got", True),
            (sample(3, 0.0, np.r_[row[:-1], np.nan]), "invalid_input", "NaN or inf (value nan at column 12)", True),
            (sample(4, 0.0, np.r_[np.inf, row[1:]]), "invalid_input", "NaN or inf (value inf at column 0)", True),
            (sample(5, 0.5, row), None, None, None),
            (sample(6, 0.25, row), "invalid_input", "time stamp goes back (previous 0.5)", True),
            (sample(7, float("nan"), row), "invalid_input", "time stamp t=nan is not finite", True),
            (sample(9, 0.6, row), "gap", f"seq 9 of stream {sid} arrived but 8 was expected", True),
            (sample(3, 0.6, row), "duplicate", f"seq 3 of stream {sid} was received before", True),
            (wire.pack(9, sid, 8, 0.7), "unknown_type", "message type 9; allowed: 1 OPEN, 2 SAMPLE", True),
            (sample(0, 0.0, row, stream=77), "unknown_stream", "SAMPLE for stream 77, which is not open", False),
            (wire.pack_json(wire.OPEN, {"run_id": "nope"}), "unknown_run",
             "run 'nope' is not served here; this service serves run(s): run", False),
            (wire.pack_json(wire.OPEN, {"colour": 1}), "bad_open", "unknown key(s) colour; allowed: run_id", False),
            (wire.pack(wire.OPEN, body=b"{not json"), "bad_json", "OPEN body is not a JSON object", False),
            (b"\x02" + sample(8, 0.7, row)[1:], "bad_version", "wire version 2; this service speaks version 1", False),
        ]
        for i, (msg, code, words, _) in enumerate(cases):
            kind, rsid, rseq, body = ask(msg)
            # the other stream goes on: ten samples of it after every bad message, alarms as in batch
            for j in range(i * 10, min(i * 10 + 10, len(good))):
                assert other.update(float(good.t[j]), good.values[j]) == batch[j]
            if code is None:
                assert kind == wire.OK
                continue
            assert kind == wire.ERROR and body["code"] == code and words in body["message"], (i, body)
        for j in range(len(cases) * 10, len(good)):
            assert other.update(float(good.t[j]), good.values[j]) == batch[j]
        assert other.close()["refused"] == 0
        raw.close(0)
        other.disconnect()
    mine = [c[1] for c in cases if c[3] is True]
    s = summary(tmp_path, sid)
    assert s["status"] == "stopped" and s["samples"] == 1 and s["refused"] == len(mine) == 10
    errors = list(csv.DictReader((tmp_path / "streams" / f"{sid}.errors.csv").open()))
    assert [e["code"] for e in errors] == mine  # each one recorded, in order
    service_errors = list(csv.DictReader((tmp_path / "errors.csv").open()))
    assert [e["code"] for e in service_errors] == [c[1] for c in cases if c[3] is False]


def test_a_client_refuses_what_is_not_a_vector_and_reports_remote_invalid_input(simulated, tmp_path):
    _, dets, test = simulated
    with running({"run": Served("run", None, dets["tpem"])}, tmp_path) as svc:
        with MonitorClient(svc.address) as client:
            client.open()
            with pytest.raises(InvalidInput, match=r"sample of shape \(2, 13\) is not a vector"):
                client.update(0.0, np.zeros((2, 13)))
            with pytest.raises(InvalidInput, match="expected 13 values"):  # the service's InvalidInput
                client.update(0.0, [1.0, 2.0])
            assert client.update(0.01, test[0].values[1]) is False


def test_an_exception_in_a_monitor_is_answered_and_the_stream_goes_on(simulated, tmp_path):
    _, dets, test = simulated
    x = test[0]
    with running({"run": Served("run", None, dets["tpem"])}, tmp_path) as svc:
        with MonitorClient(svc.address) as client:
            sid = client.open()["stream"]
            monitor = svc.streams[sid].monitor
            update = monitor.update

            def broken(t, row):
                raise RuntimeError("a bug")

            monitor.update = broken
            with pytest.raises(ServiceError, match=r"internal.*RuntimeError: a bug \(test_serve.py:\d+\)"):
                client.update(float(x.t[0]), x.values[0])
            monitor.update = update
            assert client.update(float(x.t[1]), x.values[1]) is False
            assert client.close()["refused"] == 1
    assert any("internal error on a message: RuntimeError: a bug" in line for line in svc.lines)


def test_unknown_run_ids_and_bad_arguments_are_one_line(tmp_path, capsys):
    def main(*args):
        try:
            serve.main(list(args))
            return 0
        except SystemExit as exc:
            return exc.code

    for args, words in [
        ([], "run_id=<id> (or model=<folder>) is required"),
        (["model=x", "colour=red"], "unknown argument 'colour'; allowed: run_id, model, bind"),
        (["model=x", "timeout=-1"], "timeout='-1' is invalid; allowed: a number > 0"),
        (["model=x", "bind=udp://1.2.3.4:5"], "bind='udp://1.2.3.4:5' is not a ZeroMQ address"),
        ([f"model={tmp_path}"], f"model={tmp_path} holds no fitted detector"),
    ]:
        assert main(*args) == 2, args
        err = capsys.readouterr().err
        assert err.startswith("error: ") and err.count("\n") == 1 and words in err, (args, err)


# ---------------------------------------------------------------------------------------
# the command line: a run's model, SIGTERM
# ---------------------------------------------------------------------------------------
def test_the_command_line_serves_a_saved_model_and_stops_on_sigterm(simulated, tmp_path, capsys):
    """``python -m framework.serve model=<folder>`` in this process (a subprocess would
    import skops again: seconds), a client in a thread, then SIGTERM to this process:
    the open stream is closed with its results, the service says so and returns."""
    _, dets, test = simulated
    det, x = dets["ocsvm"], test[2]
    saved.save(det, "detector", tmp_path, "detector")
    addr, out = f"tcp://127.0.0.1:{_free_port()}", tmp_path / "results"
    seen: dict = {}

    def robot():
        try:
            with MonitorClient(addr, timeout=30) as client:
                client.ping()  # answered from the serving loop: the signal handlers are in place
                seen["detector"] = client.open(robot="r")["detector"]
                seen["got"] = stream(client, x)[0]
            client = MonitorClient(addr, timeout=5)
            seen["sid"] = client.open()["stream"]
            client.update(float(x.t[0]), x.values[0])
            client.disconnect()
        finally:
            os.kill(os.getpid(), signal.SIGTERM)

    worker = threading.Thread(target=robot)
    before = signal.getsignal(signal.SIGTERM)
    worker.start()
    serve.main([f"model={tmp_path}", f"bind={addr}", f"out={out}"])
    worker.join(10)
    printed = capsys.readouterr().out
    assert signal.getsignal(signal.SIGTERM) is before  # the handlers are put back
    assert printed.startswith(f"serving  model (ocsvm) on {addr}; results in {out}")
    assert "stopped  the service stopped (SIGTERM): 1 open stream(s) closed" in printed
    assert seen["detector"] == "ocsvm" and np.array_equal(seen["got"], det.alarm(x))
    assert summary(out, seen["sid"])["status"] == "stopped" and summary(out, seen["sid"])["samples"] == 1
    assert json.loads((out / "service.json").read_text())["status"] == "stopped"


# ---------------------------------------------------------------------------------------
# 5. security
# ---------------------------------------------------------------------------------------
def test_it_binds_to_loopback_by_default_and_elsewhere_only_with_curve(simulated, tmp_path, capsys):
    assert serve.DEFAULT_BIND == "tcp://127.0.0.1:5560" and serve.is_local(serve.DEFAULT_BIND)
    for addr in ("tcp://0.0.0.0:5560", "tcp://*:5560", "tcp://192.168.1.20:5560", "tcp://eth0:5560"):
        assert not serve.is_local(addr)
        with pytest.raises(ConfigError, match="is not a loopback address: binding it needs authentication"):
            Service({"run": Served("run", None, simulated[1]["tpem"])}, bind=addr, out=tmp_path)
    with pytest.raises(SystemExit) as exc:
        serve.main(["model=whatever", "bind=tcp://0.0.0.0:5560"])  # refused before any model is loaded
    err = capsys.readouterr().err
    assert exc.value.code == 2 and err.count("\n") == 1 and "pass curve=<folder>" in err


def test_curve_lets_in_only_clients_with_an_authorised_key(simulated, tmp_path, capsys):
    _, dets, test = simulated
    keys, other = tmp_path / "keys", tmp_path / "other"
    serve.main(["keygen", f"dir={keys}", "name=robot1"])
    serve.main(["keygen", f"dir={other}", "name=intruder"])  # a key pair the service does not know
    out = capsys.readouterr().out
    assert "server key pair" in out and (keys / "clients" / "robot1.key").exists()
    assert oct((keys / "robot1.key_secret").stat().st_mode & 0o777) == "0o600"
    x = test[2]
    with running({"run": Served("run", None, dets["tpem"])}, tmp_path / "results", curve=keys) as svc:
        with MonitorClient(svc.address, server_key=keys / "server.key", client_key=keys / "robot1.key_secret") as ok:
            ok.open(robot="robot1")
            assert np.array_equal(stream(ok, x)[0], dets["tpem"].alarm(x))
        for kw in ({}, {"server_key": keys / "server.key", "client_key": other / "intruder.key_secret"}):
            bad = MonitorClient(svc.address, timeout=3, **kw)
            with pytest.raises(Refused, match="refused the connection: (the handshake failed|handshake protocol error|authentication failed)"):
                bad.open()  # libzmq reports the failed handshake: at once, not a timeout
            bad.disconnect()
        before = svc.counts["messages"]
        time.sleep(0.1)
        assert svc.counts["messages"] == before  # nothing of theirs reached the service
    (other / "clients" / "intruder.key").unlink()
    with pytest.raises(ConfigError, match="no client public key"):
        Service({"run": Served("run", None, dets["tpem"])}, out=tmp_path / "r2", curve=other).start()


# ---------------------------------------------------------------------------------------
# a run's model from MLflow, and framework.replay target=tcp://...
# ---------------------------------------------------------------------------------------
def test_replay_target_through_a_service_of_an_mlflow_run(recorded, tmp_path, capsys):
    """The one test here with an MLflow store (its creation takes seconds): the service
    loads the run's model as framework.replay does, and replay target= prints the same
    alarms as the in-process replay."""
    from framework.tracking import tracked_run

    feature, dets, trials = recorded
    uri = f"sqlite:///{tmp_path}/mlflow.db"
    old = os.getcwd()
    os.chdir(tmp_path)  # the store's artifacts go to ./mlruns
    try:
        with tracked_run({"detector": {"k": 6.0}}, uri=uri) as tracker:
            tracker.log_model(dets["tpem"], feature)
    finally:
        os.chdir(old)
    rid = tracker.run_id
    trial = tmp_path / "trial.npz"
    trials[-1].save(trial)
    models = serve.load_models({"run_id": f"runs:/{rid}/model", "tracking_uri": uri})
    assert list(models) == [rid] and models[rid].describe()["detector"] == "tpem"

    def main(module, *args):
        try:
            module.main(list(args))
            code = 0
        except SystemExit as exc:
            code = exc.code
        out, err = capsys.readouterr()
        return code, out, err

    code, local, err = main(replay, f"run_id={rid}", f"trial={trial}", f"tracking_uri={uri}")
    assert code == 0, err
    with running(models, tmp_path / "results") as svc:
        code, remote, err = main(replay, f"run_id={rid}", f"trial={trial}", f"tracking_uri={uri}",
                                 f"target={svc.address}")
        assert code == 0, err
        code, _, err = main(replay, "run_id=" + "f" * 32, f"trial={trial}", f"tracking_uri={uri}",
                            f"target={svc.address}")
    alarms = [ln for ln in local.splitlines() if ln.startswith(("ALARM", "alarms "))]
    assert alarms and alarms == [ln for ln in remote.splitlines() if ln.startswith(("ALARM", "alarms "))]
    assert f"target   {svc.address}: stream 1 of run {rid}" in remote and "send to reply over" in remote
    assert code == 2 and err.startswith("error: cannot load run 'ffff") and err.count("\n") == 1
    code, _, err = main(serve, "run_id=0123456789abcdef", f"tracking_uri={uri}")
    assert code == 2 and err.startswith("error: cannot load run '0123456789abcdef'") and err.count("\n") == 1
