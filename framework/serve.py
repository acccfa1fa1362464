"""``python -m framework.serve run_id=<id>[,<id>...] [bind=tcp://127.0.0.1:5560] [key=value ...]``

Serves the monitors fitted by MLflow runs to robot controllers over ZeroMQ. One process
holds many streams at once (one per robot or skill execution), each with its own monitor
state; a stream's samples are rows of the run's fitted feature (the detector's input
columns, listed in the OPENED reply), sent as raw little-endian float64. Every sample is
answered on the same socket (OK, with the ALARM flag and the channels over threshold
while the monitor is in alarm, or ERROR naming the problem); ``pub=<address>`` also
publishes every alarm on a PUB socket, which drops messages for a subscriber that does
not keep up (ZeroMQ's high-water mark, ``pub_hwm``) and so never blocks intake. The wire
format: framework/wire.py and docs/serve.md; the client: framework.client.MonitorClient.

Arguments (key=value):

- ``run_id``     the run(s) whose fitted model is served (``runs:/<id>/model`` works too);
                 or ``model=<folder>`` a folder with ``detector.skops``/``.json`` (a run's
                 ``model/`` artifact folder), served under the id ``model``
- ``bind``       the intake (ROUTER) address, default ``tcp://127.0.0.1:5560``; an
                 address other than loopback (or ``ipc://``) needs ``curve=<folder>``
- ``pub``        an optional PUB address for alarms (``pub_hwm``, default 1000 messages)
- ``curve``      a key folder made by ``python -m framework.serve keygen dir=<folder>``:
                 ZeroMQ CURVE with ``<folder>/server.key_secret``; only the clients whose
                 public keys lie in ``<folder>/clients/`` are let in
- ``timeout``    s without a message after which a stream is closed (default 10)
- ``out``        the folder the streams' results go to (default ``serve_results``):
                 ``streams/<id>.json`` (counts, latency, status), ``streams/<id>.alarms.csv``
                 (every sample in alarm: seq, t, channels), ``streams/<id>.errors.csv``
                 (every refused message), ``streams.csv`` (one row per stream),
                 ``errors.csv`` (refused messages of no stream); open streams are
                 checkpointed every ``checkpoint`` s (default 1)
- ``max_streams`` (256), ``max_message`` (bytes, 65536), ``tracking_uri``, ``--trust``

``python -m framework.serve keygen dir=<folder> [name=client]`` writes the server's key
pair (once) and a client key pair: ``<folder>/<name>.key_secret`` for the client,
``<folder>/clients/<name>.key`` for the service.
"""
from __future__ import annotations

import csv
import io
import json
import math
import os
import signal
import socket
import sys
import time
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from framework import wire
from framework.errors import ConfigError, FrameworkError, InvalidInput, help_requested, one_line_errors
from framework.replay import watch_scores

USAGE = ("python -m framework.serve run_id=<id>[,<id>...] [bind=tcp://127.0.0.1:5560] [pub=<address>] "
         "[curve=<key folder>] [timeout=<s>] [out=<folder>] [--trust]  |  python -m framework.serve keygen dir=<folder>")
KEYS = ("run_id", "model", "bind", "pub", "pub_hwm", "curve", "timeout", "out", "checkpoint", "max_streams",
        "max_message", "tracking_uri")
DEFAULT_BIND = "tcp://127.0.0.1:5560"
#: ZeroMQ drops the connection of a peer that sends a message larger than this (its own
#: guard, ZMQ_MAXMSGSIZE); up to it, a message over ``max_message`` is answered with an error
HARD_MESSAGE_LIMIT = 16 * 2 ** 20
#: latency histogram: 1 µs bins up to this many µs, then one overflow bin
LATENCY_BINS = 20000
#: a stream's open keys
OPEN_KEYS = ("run_id", "robot", "resume", "max_gap")


def _now_iso() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%S", time.localtime()) + f".{int(time.time() * 1000) % 1000:03d}"


@dataclass
class Served:
    """A fitted model the service serves under ``run_id``."""

    run_id: str
    feature: Any
    detector: Any

    @property
    def columns(self) -> list[str] | None:
        cols = getattr(self.detector, "columns_", None)
        return None if cols is None else [str(c) for c in cols]

    def describe(self) -> dict[str, Any]:
        d, f = self.detector, self.feature
        return {"run_id": self.run_id, "detector": getattr(d, "plugin_name", None) or type(d).__name__,
                "feature": None if f is None else (getattr(f, "plugin_name", None) or type(f).__name__),
                "columns": self.columns, "channels": [str(c) for c in d.channel_names()],
                "threshold": float(d.threshold)}


class Stream:
    """One monitoring stream: its monitor, sequence, counts and unwritten results."""

    def __init__(self, sid: int, served: Served, robot: str | None, max_gap: float | None, instance: str):
        self.id = sid
        self.served = served
        self.robot = robot
        self.monitor = served.detector.monitor()
        if max_gap is not None:
            self.monitor.max_gap = max_gap
        self.scores = watch_scores(self.monitor)
        self.threshold = float(served.detector.threshold)
        self.channels = [str(c) for c in served.detector.channel_names()]
        self.instance = instance
        self.next_seq = 0
        self.last_seen = time.monotonic()
        self.opened = _now_iso()
        self.samples = self.refused = self.phases = self.alarm_samples = self.onsets = 0
        self.first_alarm_t: float | None = None
        self.in_alarm = False
        self.last_t: float | None = None
        self.hist = [0] * (LATENCY_BINS + 1)
        self.lat_max = 0.0
        self.alarm_rows: list[str] = []
        self.error_rows: list[str] = []
        self.dirty = True
        self.last_checkpoint = 0.0
        self.resumes = 0
        self.owner: bytes | None = None  # the connection (ROUTER identity) that opened or last resumed it

    def over(self) -> list[int]:
        s = self.scores[0]
        if s is None:
            return []
        thr = self.threshold
        return [i for i, v in enumerate(s) if v > thr]

    def latency(self) -> dict[str, float | None]:
        n = sum(self.hist)
        if not n:
            return {"median": None, "p99": None, "max": None}
        cum = np.cumsum(self.hist)

        def q(p):
            return float(np.searchsorted(cum, p * n) + 1)  # upper edge of the bin, µs

        return {"median": q(0.5), "p99": q(0.99), "max": round(self.lat_max, 1)}

    def summary(self, status: str, reason: str | None = None, closed: str | None = None) -> dict[str, Any]:
        lat = self.latency()
        return {"stream": self.id, "status": status, "reason": reason, "run_id": self.served.run_id,
                "robot": self.robot, "instance": self.instance, "opened": self.opened, "closed": closed,
                "samples": self.samples, "refused": self.refused, "phases": self.phases,
                "alarm_samples": self.alarm_samples, "alarm_onsets": self.onsets, "first_alarm_t": self.first_alarm_t,
                "last_seq": self.next_seq - 1, "last_t": self.last_t, "resumes": self.resumes,
                "latency_median_us": lat["median"], "latency_p99_us": lat["p99"], "latency_max_us": lat["max"],
                "alarms_file": f"{self.id}.alarms.csv", "errors_file": f"{self.id}.errors.csv"}


SUMMARY_COLUMNS = ("stream", "status", "reason", "run_id", "robot", "instance", "opened", "closed", "samples",
                   "refused", "phases", "alarm_samples", "alarm_onsets", "first_alarm_t", "last_seq", "last_t",
                   "resumes", "latency_median_us", "latency_p99_us", "latency_max_us")


class Results:
    """The results folder: per stream a JSON summary (replaced atomically), an alarms and
    an errors CSV (appended in whole lines, one write each); the table of all streams."""

    def __init__(self, folder: str | Path):
        self.root = Path(folder)
        self.streams = self.root / "streams"
        try:
            self.streams.mkdir(parents=True, exist_ok=True)
            probe = self.root / f".probe-{os.getpid()}"
            probe.write_text("")
            probe.unlink()
        except OSError as exc:
            from framework.errors import StorageError

            raise StorageError.of(exc, f"write the results folder {self.root}", "set out=<folder>") from None
        self.known: dict[int, dict[str, Any]] = {}

    def _atomic(self, path: Path, text: str) -> None:
        # written whole then renamed: a killed service leaves the old or the new file, never
        # half of one; no fsync (it stalls the loop for milliseconds), so a power cut may
        # lose the last seconds
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        with open(tmp, "w") as fh:
            fh.write(text)
        os.replace(tmp, path)

    def _append(self, path: Path, header: str, rows: list[str]) -> None:
        new = not path.exists()
        data = ((header if new else "") + "".join(rows)).encode()
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
        try:
            os.write(fd, data)
        finally:
            os.close(fd)

    def flush(self, st: Stream, status: str, reason: str | None = None, closed: str | None = None) -> dict[str, Any]:
        """Write what ``st`` has not written yet and its summary."""
        if st.alarm_rows:
            self._append(self.streams / f"{st.id}.alarms.csv", "seq,t,channels\n", st.alarm_rows)
            st.alarm_rows = []
        if st.error_rows:
            self._append(self.streams / f"{st.id}.errors.csv", "seq,t,code,message\n", st.error_rows)
            st.error_rows = []
        summary = st.summary(status, reason, closed)
        self._atomic(self.streams / f"{st.id}.json", json.dumps(summary, indent=1) + "\n")
        self.known[st.id] = summary
        return summary

    def service_error(self, row: str) -> None:
        self._append(self.root / "errors.csv", "time,stream,seq,t,code,message\n", [row])

    def table(self) -> None:
        out = io.StringIO()
        w = csv.writer(out, lineterminator="\n")
        w.writerow(SUMMARY_COLUMNS)
        for sid in sorted(self.known):
            s = self.known[sid]
            w.writerow(["" if s.get(k) is None else s.get(k) for k in SUMMARY_COLUMNS])
        self._atomic(self.root / "streams.csv", out.getvalue())

    def write_service(self, info: dict[str, Any]) -> None:
        self._atomic(self.root / "service.json", json.dumps(info, indent=1) + "\n")

    @staticmethod
    def _whole_lines(path: Path) -> int:
        """Cut a CSV to its last complete line (a write cut short by a kill); the number of
        data rows left."""
        if not path.exists():
            return 0
        data = path.read_bytes()
        if data and not data.endswith(b"\n"):
            data = data[:data.rfind(b"\n") + 1]
            with open(path, "r+b") as fh:
                fh.truncate(len(data))
        return max(data.count(b"\n") - 1, 0)

    def recover(self, restarted: str) -> tuple[int, list[dict[str, Any]]]:
        """Read the summaries a previous service left; the streams it left open are
        marked ``lost`` (their CSVs cut to whole lines, counts taken from them). Returns
        (the next free stream id, the lost streams' summaries)."""
        last, lost = 0, []
        for path in sorted(self.streams.glob("*.json")):
            try:
                s = json.loads(path.read_text())
                sid = int(s["stream"])
            except (ValueError, KeyError, TypeError, OSError):
                print(f"warning: {path} is not a stream summary; left alone", file=sys.stderr)
                continue
            last = max(last, sid)
            if s.get("status") == "open":
                s["alarm_samples"] = self._whole_lines(self.streams / f"{sid}.alarms.csv")
                s["refused"] = self._whole_lines(self.streams / f"{sid}.errors.csv")
                s["status"] = "lost"
                s["reason"] = (f"the service stopped without closing the stream (restarted {restarted}); "
                               f"results up to seq {s.get('last_seq')} (the last checkpoint)")
                self._atomic(path, json.dumps(s, indent=1) + "\n")
                lost.append(s)
            self.known[sid] = s
        return last + 1, lost


def is_local(address: str) -> bool:
    """Whether ``address`` binds to this host only: tcp on a loopback address, ipc, inproc."""
    scheme, _, rest = address.partition("://")
    if scheme in ("ipc", "inproc"):
        return True
    if scheme != "tcp":
        return False
    host = rest.rsplit(":", 1)[0].strip("[]")
    return host in ("localhost", "::1") or host.startswith("127.")


def _check_address(address: str, what: str) -> None:
    scheme, sep, rest = address.partition("://")
    if not sep or scheme not in ("tcp", "ipc", "inproc") or not rest:
        raise ConfigError(f"{what}={address!r} is not a ZeroMQ address; allowed: tcp://<host>:<port> "
                          "(e.g. tcp://127.0.0.1:5560; port * picks a free one), ipc://<path>, inproc://<name>")


class Service:
    """The monitor service: a ROUTER socket for intake (DEALER or REQ clients), an
    optional PUB socket for alarms, one Stream per open stream, results in ``out``.
    ``start()`` binds; ``serve()`` runs the loop until ``stop_requested`` is set;
    ``stop()`` closes every stream (results written) and the sockets."""

    def __init__(self, models: dict[str, Served], bind: str = DEFAULT_BIND, out: str | Path = "serve_results",
                 pub: str | None = None, pub_hwm: int = 1000, timeout: float = 10.0, checkpoint: float = 1.0,
                 max_streams: int = 256, max_message: int = 65536, curve: str | Path | None = None,
                 log: Callable[[str], None] | None = None, context=None, pub_sndbuf: int | None = None):
        if not models:
            raise ConfigError("the service needs a model: give run_id=<id> or model=<folder>")
        _check_address(bind, "bind")
        if pub:
            _check_address(pub, "pub")
        for addr, what in ((bind, "bind"), (pub, "pub")):
            if addr and not is_local(addr) and curve is None:
                raise ConfigError(f"{what}={addr} is not a loopback address: binding it needs authentication; make keys "
                                  "with `python -m framework.serve keygen dir=<folder>` and pass curve=<folder>")
        if not (timeout > 0 and math.isfinite(timeout)):
            raise ConfigError(f"timeout={timeout!r} is invalid; allowed: seconds > 0")
        self.models = models
        self.bind, self.pub_address, self.pub_hwm, self.pub_sndbuf = bind, pub, int(pub_hwm), pub_sndbuf
        self.timeout, self.checkpoint = float(timeout), float(checkpoint)
        self.max_streams, self.max_message = int(max_streams), int(max_message)
        self.curve = Path(curve) if curve is not None else None
        self.log = log or (lambda line: print(line, file=sys.stderr, flush=True))
        self.results = Results(out)
        self.instance = uuid.uuid4().hex[:12]
        self.started = _now_iso()
        self.next_id, lost = self.results.recover(self.started)
        self.lost = {int(s["stream"]): s for s in lost}
        self.closed: dict[int, dict[str, Any]] = {}
        self.streams: dict[int, Stream] = {}
        self.counts = {"messages": 0, "refused_without_stream": 0}
        self.stop_requested = False
        self._ctx = context
        self._auth = None
        self.router = self.pubsock = None
        self.address = self.pub_bound = None
        if lost:
            self.log(f"serve: {len(lost)} stream(s) of the previous service were left open: marked lost "
                     f"({', '.join(str(s['stream']) for s in lost)})")

    # -- sockets ---------------------------------------------------------------------------
    def _curve_keys(self):
        import zmq.auth

        secret = self.curve / "server.key_secret"
        clients = self.curve / "clients"
        if not secret.is_file():
            raise ConfigError(f"curve={self.curve}: {secret} is missing; make it with "
                              f"`python -m framework.serve keygen dir={self.curve}`")
        if not clients.is_dir() or not any(clients.glob("*.key")):
            raise ConfigError(f"curve={self.curve}: no client public key (*.key) in {clients}: no client could "
                              f"connect; add one with `python -m framework.serve keygen dir={self.curve} name=<client>`")
        try:
            public, private = zmq.auth.load_certificate(str(secret))
        except (OSError, ValueError) as exc:
            raise ConfigError(f"curve={self.curve}: {secret} is not a CURVE secret key file ({exc})") from None
        if not private:
            raise ConfigError(f"curve={self.curve}: {secret} holds no secret key")
        return public, private, clients

    def _secure(self, sock, keys) -> None:
        public, private, _ = keys
        sock.curve_secretkey = private
        sock.curve_publickey = public
        sock.curve_server = True

    def start(self) -> "Service":
        import zmq

        self._ctx = self._ctx or zmq.Context()
        keys = None
        if self.curve is not None:
            from zmq.auth.thread import ThreadAuthenticator

            keys = self._curve_keys()
            self._auth = ThreadAuthenticator(self._ctx)
            self._auth.start()
            self._auth.configure_curve(domain="*", location=str(keys[2]))
        self.router = self._ctx.socket(zmq.ROUTER)
        self.router.setsockopt(zmq.LINGER, 0)
        self.router.setsockopt(zmq.MAXMSGSIZE, HARD_MESSAGE_LIMIT)
        self.router.setsockopt(zmq.RCVHWM, 100000)
        self.router.setsockopt(zmq.SNDHWM, 100000)
        if keys:
            self._secure(self.router, keys)
        self.address = self._bind(self.router, self.bind, "bind")
        if self.pub_address:
            self.pubsock = self._ctx.socket(zmq.PUB)
            self.pubsock.setsockopt(zmq.LINGER, 0)
            self.pubsock.setsockopt(zmq.SNDHWM, self.pub_hwm)
            if self.pub_sndbuf:  # the kernel's send buffer per subscriber (bytes; default: the OS's)
                self.pubsock.setsockopt(zmq.SNDBUF, int(self.pub_sndbuf))
            if keys:
                self._secure(self.pubsock, keys)
            self.pub_bound = self._bind(self.pubsock, self.pub_address, "pub")
        self._write_service("running")
        return self

    def _bind(self, sock, address: str, what: str) -> str:
        import zmq

        try:
            sock.bind(address)
        except zmq.ZMQError as exc:
            self._close_sockets()
            raise ConfigError(f"cannot bind {what}={address}: {exc.strerror} (another service on that port? "
                              f"pick another with {what}=...)") from None
        return sock.getsockopt_string(zmq.LAST_ENDPOINT)

    def _write_service(self, status: str, reason: str | None = None) -> None:
        self.results.write_service({
            "status": status, "reason": reason, "instance": self.instance, "started": self.started,
            "stopped": None if status == "running" else _now_iso(), "pid": os.getpid(), "host": socket.gethostname(),
            "bind": self.address, "pub": self.pub_bound, "curve": self.curve is not None,
            "runs": [m.describe() for m in self.models.values()], "timeout_s": self.timeout,
            "streams_opened": len(self.results.known), "open": len(self.streams), **self.counts})

    # -- the loop --------------------------------------------------------------------------
    def serve(self, until: Callable[[], bool] | None = None) -> None:
        """Answer messages until ``stop_requested`` (or ``until()``) is true."""
        import zmq

        router = self.router
        tick = min(0.02, self.timeout / 4)
        # a blocking receive with a timeout: one call per message, the GIL released while waiting
        router.setsockopt(zmq.RCVTIMEO, max(1, int(tick * 1000)))
        recv, again, clock, handle = router.recv_multipart, zmq.Again, time.monotonic, self.handle
        next_house = clock() + tick
        while not self.stop_requested and not (until and until()):
            try:
                frames = recv()
            except again:
                pass
            else:
                try:
                    handle(frames)
                except Exception as exc:  # noqa: BLE001 - a bug in a monitor must not end every stream
                    self._internal(frames, exc)
            now = clock()
            if now >= next_house:
                self.housekeeping(now)
                next_house = now + tick

    def _internal(self, frames: list[bytes], exc: Exception) -> None:
        """An unexpected exception while handling a message: logged with its place, and the
        message answered ``internal`` (the stream goes on)."""
        import traceback

        where = traceback.extract_tb(exc.__traceback__)[-1]
        text = f"{type(exc).__name__}: {exc} ({Path(where.filename).name}:{where.lineno})"
        self.log(f"serve: internal error on a message: {text}")
        sid = seq = 0
        t = 0.0
        if len(frames[-1]) >= wire.HEADER_SIZE:
            _, _, _, sid, seq, t = wire.HEADER.unpack_from(frames[-1])
        try:
            self._error(frames[:-1], "internal", text, sid, seq, t, self.streams.get(sid))
        except Exception as again:  # noqa: BLE001 - even the answer failed: the log line stays
            self.log(f"serve: could not answer it: {type(again).__name__}: {again}")

    def housekeeping(self, now: float) -> None:
        for st in list(self.streams.values()):
            if now - st.last_seen > self.timeout:
                self.close_stream(st, "timed_out", f"no message for {self.timeout:g} s (timeout)")
        due = [st for st in self.streams.values() if st.dirty and now - st.last_checkpoint >= self.checkpoint]
        for st in due[:2]:  # spread the writes over the ticks
            self.results.flush(st, "open")
            st.dirty, st.last_checkpoint = False, now

    def stop(self, reason: str = "the service stopped") -> None:
        """Close every open stream (status ``stopped``, results written), then the sockets."""
        for st in list(self.streams.values()):
            self.close_stream(st, "stopped", reason)
        self._write_service("stopped", reason)
        self._close_sockets()

    def _close_sockets(self) -> None:
        for sock in (self.router, self.pubsock):
            if sock is not None:
                sock.close(0)
        self.router = self.pubsock = None
        if self._auth is not None:
            self._auth.stop()
            self._auth = None

    def close_stream(self, st: Stream, status: str, reason: str) -> dict[str, Any]:
        del self.streams[st.id]
        summary = self.results.flush(st, status, reason, _now_iso())
        self.results.table()
        self.closed[st.id] = summary
        self.log(f"serve: stream {st.id} ({st.robot or 'no robot named'}) {status}: {reason}; {st.samples} samples, "
                 f"{st.alarm_samples} in alarm, {st.refused} refused")
        return summary

    # -- messages --------------------------------------------------------------------------
    def _reply(self, env: list, msg: bytes) -> None:
        self.router.send_multipart(env + [msg])

    def _error(self, env, code: str, message: str, stream: int = 0, seq: int = 0, t: float = 0.0,
               st: Stream | None = None) -> None:
        if st is not None:
            st.refused += 1
            st.dirty = True
            st.error_rows.append(_csv_row(seq, repr(t), code, message))
        else:
            self.counts["refused_without_stream"] += 1
            self.results.service_error(_csv_row(_now_iso(), stream, seq, repr(t), code, message))
        self._reply(env, wire.pack_json(wire.ERROR, {"code": code, "message": message}, stream, seq, t))

    def handle(self, frames: list[bytes]) -> None:
        t_in = time.perf_counter()
        self.counts["messages"] += 1
        env, msg = frames[:-1], frames[-1]
        n = len(msg)
        if n < wire.HEADER_SIZE:
            return self._error(env, "truncated", f"message of {n} bytes is shorter than the {wire.HEADER_SIZE}-byte "
                                                 "header (version, type, flags, stream, seq, t)")
        version, kind, _flags, sid, seq, t = wire.HEADER.unpack_from(msg)
        if version != wire.VERSION:
            return self._error(env, "bad_version", f"wire version {version}; this service speaks version "
                                                   f"{wire.VERSION}", sid, seq, t)
        if kind == wire.SAMPLE:
            return self._sample(env, msg, sid, seq, t, t_in)
        if n > self.max_message:
            return self._error(env, "oversized", f"message of {n} bytes is larger than max_message="
                                                 f"{self.max_message} bytes", sid, seq, t)
        try:
            body = wire.json_body(memoryview(msg)[wire.HEADER_SIZE:]) if kind in (wire.OPEN, wire.PHASE, wire.CLOSE) else {}
        except (ValueError, UnicodeDecodeError) as exc:
            return self._error(env, "bad_json", f"{wire.NAMES[kind]} body is not a JSON object ({exc})", sid, seq, t,
                               self.streams.get(sid))
        if kind == wire.OPEN:
            return self._open(env, body)
        if kind == wire.PHASE:
            return self._phase(env, body, sid, seq, t)
        if kind == wire.CLOSE:
            return self._close(env, body, sid, seq, t)
        if kind == wire.PING:
            return self._reply(env, wire.pack_json(wire.PONG, {"instance": self.instance, "started": self.started,
                                                               "streams": len(self.streams),
                                                               "runs": list(self.models)}))
        return self._error(env, "unknown_type", f"message type {kind}; allowed: "
                                                + ", ".join(f"{k} {wire.NAMES[k]}" for k in wire.REQUESTS),
                           sid, seq, t, self.streams.get(sid))

    def _no_stream(self, env, kind: int, sid: int, seq: int, t: float) -> None:
        if sid in self.closed:
            s = self.closed[sid]
            return self._error(env, "closed_stream", f"stream {sid} was closed ({s['status']}: {s['reason']}) at "
                                                     f"{s['closed']}; results in {self.results.streams / s['alarms_file']}"
                                                     " and .json: open a new stream", sid, seq, t)
        if sid in self.lost:
            s = self.lost[sid]
            return self._error(env, "restarted", f"stream {sid} was open when the service stopped; the service "
                                                 f"restarted at {self.started} (instance {self.instance}); its "
                                                 f"results up to seq {s.get('last_seq')} are in "
                                                 f"{self.results.streams / f'{sid}.json'}: open a new stream",
                               sid, seq, t)
        opened = ", ".join(map(str, sorted(self.streams))) or "none"
        return self._error(env, "unknown_stream", f"{wire.NAMES.get(kind, kind)} for stream {sid}, which is not open "
                                                  f"on this service (open streams: {opened}); open one first",
                           sid, seq, t)

    def _sequence(self, env, st: Stream, seq: int, t: float) -> bool:
        if env[0] != st.owner:
            self._error(env, "superseded", f"stream {st.id} was resumed from another connection: a message of the "
                                           f"earlier one (seq {seq}) is not processed", st.id, seq, t, st)
            return False
        if seq == st.next_seq:
            return True
        if seq < st.next_seq:
            self._error(env, "duplicate", f"seq {seq} of stream {st.id} was received before (next expected "
                                          f"{st.next_seq}): not processed again", st.id, seq, t, st)
        else:
            self._error(env, "gap", f"seq {seq} of stream {st.id} arrived but {st.next_seq} was expected: "
                                    f"{seq - st.next_seq} message(s) missing; not processed, send from seq "
                                    f"{st.next_seq}", st.id, seq, t, st)
        return False

    def _sample(self, env, msg: bytes, sid: int, seq: int, t: float, t_in: float) -> None:
        st = self.streams.get(sid)
        if st is None:
            return self._no_stream(env, wire.SAMPLE, sid, seq, t)
        st.last_seen = time.monotonic()
        n = len(msg)
        if n > self.max_message:
            st.next_seq += seq == st.next_seq and env[0] == st.owner
            return self._error(env, "oversized", f"message of {n} bytes is larger than max_message="
                                                 f"{self.max_message} bytes", sid, seq, t, st)
        if not self._sequence(env, st, seq, t):
            return
        st.next_seq += 1
        st.dirty = True
        body = n - wire.HEADER_SIZE
        if body % 8:
            return self._error(env, "truncated", f"sample body of {body} bytes is not a whole number of float64 "
                                                 "values (8 bytes each)", sid, seq, t, st)
        x = np.frombuffer(msg, "<f8", offset=wire.HEADER_SIZE)
        st.scores[0] = None
        try:
            fired = st.monitor.update(t, x)
        except InvalidInput as exc:
            return self._error(env, "invalid_input", str(exc), sid, seq, t, st)
        st.samples += 1
        st.last_t = t
        if fired:
            over = st.over()
            names = st.channels
            st.alarm_samples += 1
            if not st.in_alarm:
                st.onsets += 1
                if st.first_alarm_t is None:
                    st.first_alarm_t = t
            st.alarm_rows.append(f"{seq},{t!r},{'|'.join(names[i] if i < len(names) else str(i) for i in over)}\n")
            body_out = np.asarray(over, "<u2").tobytes()
            reply = wire.HEADER.pack(wire.VERSION, wire.OK, wire.FLAG_ALARM, sid, seq, t) + body_out
            self.router.send_multipart(env + [reply])
            if self.pubsock is not None:
                self._publish(wire.HEADER.pack(wire.VERSION, wire.ALARM, wire.FLAG_ALARM, sid, seq, t) + body_out)
        else:
            self.router.send_multipart(env + [wire.HEADER.pack(wire.VERSION, wire.OK, 0, sid, seq, t)])
        st.in_alarm = fired
        us = (time.perf_counter() - t_in) * 1e6
        st.hist[min(int(us), LATENCY_BINS)] += 1
        if us > st.lat_max:
            st.lat_max = us

    def _publish(self, msg: bytes) -> None:
        import zmq

        try:  # a PUB socket drops at its high-water mark rather than block; NOBLOCK guards the rest
            self.pubsock.send_multipart([wire.ALARM_TOPIC, msg], zmq.NOBLOCK)
        except zmq.Again:
            pass

    def _phase(self, env, body: dict, sid: int, seq: int, t: float) -> None:
        st = self.streams.get(sid)
        if st is None:
            return self._no_stream(env, wire.PHASE, sid, seq, t)
        st.last_seen = time.monotonic()
        if not self._sequence(env, st, seq, t):
            return
        st.next_seq += 1
        st.dirty = True
        name = body.get("name")
        if not isinstance(name, str) or not name:
            return self._error(env, "bad_phase", 'PHASE body needs {"name": "<phase name>"}', sid, seq, t, st)
        if not math.isfinite(t):
            return self._error(env, "bad_phase", f"phase {name!r} at t={t}: the time stamp is not finite", sid, seq, t, st)
        try:
            st.monitor.enter_phase(name, t)
        except (InvalidInput, ConfigError) as exc:
            return self._error(env, "bad_phase", str(exc), sid, seq, t, st)
        st.phases += 1
        self._reply(env, wire.pack(wire.OK, sid, seq, t))

    def _open(self, env, body: dict) -> None:
        unknown = sorted(set(body) - set(OPEN_KEYS))
        if unknown:
            return self._error(env, "bad_open", f"OPEN has unknown key(s) {', '.join(unknown)}; allowed: "
                                                f"{', '.join(OPEN_KEYS)}")
        resume = body.get("resume")
        if resume is not None:
            if not isinstance(resume, int) or isinstance(resume, bool):
                return self._error(env, "bad_open", f"resume={resume!r} is not a stream id (an integer)")
            st = self.streams.get(resume)
            if st is None:
                return self._no_stream(env, wire.OPEN, resume, 0, 0.0)
            st.last_seen = time.monotonic()
            st.resumes += 1
            st.owner = env[0]
            st.dirty = True
            return self._reply(env, wire.pack_json(wire.OPENED, self._opened(st), st.id, st.next_seq))
        run_id = body.get("run_id")
        if run_id is None and len(self.models) == 1:
            run_id = next(iter(self.models))
        if run_id not in self.models:
            served = ", ".join(self.models)
            what = "OPEN names no run_id" if run_id is None else f"run {run_id!r} is not served here"
            return self._error(env, "unknown_run", f"{what}; this service serves run(s): {served}")
        robot = body.get("robot")
        if robot is not None and not isinstance(robot, str):
            return self._error(env, "bad_open", f"robot={robot!r} is not a string")
        max_gap = body.get("max_gap")
        if max_gap is not None and not (isinstance(max_gap, (int, float)) and not isinstance(max_gap, bool)
                                        and max_gap > 0 and math.isfinite(max_gap)):
            return self._error(env, "bad_open", f"max_gap={max_gap!r} is invalid; allowed: seconds > 0 or null")
        if len(self.streams) >= self.max_streams:
            return self._error(env, "too_many_streams", f"{len(self.streams)} streams are open, the most this "
                                                        f"service holds (max_streams={self.max_streams})")
        try:
            st = Stream(self.next_id, self.models[run_id], robot, max_gap, self.instance)
        except FrameworkError as exc:
            return self._error(env, "bad_open", str(exc))
        self.next_id += 1
        st.owner = env[0]
        self.streams[st.id] = st
        self.results.flush(st, "open")
        st.last_checkpoint = time.monotonic()
        self._reply(env, wire.pack_json(wire.OPENED, self._opened(st), st.id, 0))

    def _opened(self, st: Stream) -> dict[str, Any]:
        return {"stream": st.id, "next_seq": st.next_seq, "robot": st.robot, "instance": self.instance,
                "timeout_s": self.timeout, **st.served.describe()}

    def _close(self, env, body: dict, sid: int, seq: int, t: float) -> None:
        st = self.streams.get(sid)
        if st is None:
            if sid in self.closed:  # a repeated CLOSE (its reply was lost): the same summary
                return self._reply(env, wire.pack_json(wire.CLOSED, self.closed[sid], sid, seq, t))
            return self._no_stream(env, wire.CLOSE, sid, seq, t)
        reason = body.get("reason")
        summary = self.close_stream(st, "closed", str(reason) if reason else "closed by the client")
        self._reply(env, wire.pack_json(wire.CLOSED, summary, sid, seq, t))


def _csv_row(*cells) -> str:
    out = io.StringIO()
    csv.writer(out, lineterminator="\n").writerow(["" if c is None else c for c in cells])
    return out.getvalue()


# ---------------------------------------------------------------------------------------
# command line
# ---------------------------------------------------------------------------------------
def parse_args(argv: list[str]) -> dict[str, str]:
    """``key=value`` arguments and ``--trust`` (framework.replay's parser: one for the
    command-line tools); the service takes no ``dataset.<key>``."""
    from framework.replay import parse_args as parse_key_values

    opts, dataset = parse_key_values(argv, KEYS, USAGE, required=())
    if dataset:
        raise ConfigError(f"unknown argument 'dataset.{next(iter(dataset))}'; allowed: {', '.join(KEYS)}, --trust")
    if not opts.get("run_id") and not opts.get("model"):
        raise ConfigError(f"run_id=<id> (or model=<folder>) is required; usage: {USAGE}")
    return opts


def _number(opts: dict, key: str, default: float, integer: bool = False) -> float:
    value = opts.get(key)
    if value in (None, ""):
        return default
    try:
        v = int(value) if integer else float(value)
    except ValueError:
        v = -1
    if not (v > 0 and math.isfinite(v)):
        raise ConfigError(f"{key}={value!r} is invalid; allowed: {'an integer' if integer else 'a number'} > 0")
    return v


def run_ids(value: str) -> list[str]:
    """``a,b`` or ``runs:/<id>/model`` -> run ids."""
    out = []
    for part in (p.strip() for p in value.split(",")):
        if not part:
            continue
        if part.startswith("runs:/"):
            part = part[len("runs:/"):].split("/")[0]
        out.append(part)
    return out


def load_models(opts: dict[str, str]) -> dict[str, Served]:
    """The fitted models ``run_id`` (through framework.replay's loading) and ``model`` name."""
    from framework.replay import _load_model  # the run loading and its one-line errors

    trust = opts.get("trust") == "true"
    models: dict[str, Served] = {}
    uri = opts.get("tracking_uri") or os.environ.get("MLFLOW_TRACKING_URI")
    for rid in run_ids(opts.get("run_id", "")):
        feature, detector = _load_model(rid, uri, trust=trust)
        models[rid] = Served(rid, feature, detector)
    if opts.get("model"):
        from framework import models as saved

        folder = Path(opts["model"])
        if not (folder / f"detector{saved.MODEL_SUFFIX}").exists() and not (folder / f"detector{saved.PICKLE_SUFFIX}").exists():
            raise ConfigError(f"model={folder} holds no fitted detector (detector.skops and detector.json)")
        detector = saved.load(folder, "detector", "detector", trust=trust)
        has_feature = (folder / f"feature{saved.MODEL_SUFFIX}").exists()
        feature = saved.load(folder, "feature", "feature", trust=trust) if has_feature else None
        models["model"] = Served("model", feature, detector)
    return models


def keygen(argv: list[str]) -> None:
    """``keygen dir=<folder> [name=client]``: the server's CURVE key pair (made once) and a client's."""
    import shutil
    import tempfile

    import zmq.auth

    opts = dict(a.partition("=")[::2] for a in argv)
    bad = [a for a in argv if "=" not in a or a.split("=")[0] not in ("dir", "name")]
    if bad or not opts.get("dir"):
        raise ConfigError("usage: python -m framework.serve keygen dir=<folder> [name=<client name>]")
    folder, name = Path(opts["dir"]), opts.get("name") or "client"
    if name == "server" or not name.replace("-", "").replace("_", "").isalnum():
        raise ConfigError(f"name={name!r} is invalid; allowed: letters, digits, - and _ (not 'server')")
    (folder / "clients").mkdir(parents=True, exist_ok=True)
    if not (folder / "server.key_secret").exists():
        zmq.auth.create_certificates(str(folder), "server")
        print(f"server key pair: {folder / 'server.key_secret'} (the service's; keep it private), "
              f"{folder / 'server.key'} (public: give it to the clients)")
    if (folder / f"{name}.key_secret").exists():
        raise ConfigError(f"{folder / f'{name}.key_secret'} exists; pick another name=")
    with tempfile.TemporaryDirectory() as tmp:
        public, secret = zmq.auth.create_certificates(tmp, name)
        shutil.move(secret, folder / f"{name}.key_secret")
        shutil.move(public, folder / "clients" / f"{name}.key")
    os.chmod(folder / f"{name}.key_secret", 0o600)
    os.chmod(folder / "server.key_secret", 0o600)
    print(f"client {name!r}: {folder / f'{name}.key_secret'} (the client's), {folder / 'clients' / f'{name}.key'} "
          f"(authorises it at the service)")


def main(argv: list[str] | None = None) -> None:
    argv = list(sys.argv[1:] if argv is None else argv)
    if help_requested(argv, __doc__):
        return
    with one_line_errors():
        if argv and argv[0] == "keygen":
            keygen(argv[1:])
            return
        opts = parse_args(argv)
        # check the arguments before the (slow) model loading, then load and start
        _check_service_args(opts)
        models = load_models(opts)
        service = Service(models, bind=opts.get("bind") or DEFAULT_BIND, out=opts.get("out") or "serve_results",
                          pub=opts.get("pub") or None, pub_hwm=int(_number(opts, "pub_hwm", 1000, integer=True)),
                          timeout=_number(opts, "timeout", 10.0), checkpoint=_number(opts, "checkpoint", 1.0),
                          max_streams=int(_number(opts, "max_streams", 256, integer=True)),
                          max_message=int(_number(opts, "max_message", 65536, integer=True)),
                          curve=opts.get("curve") or None)
        service.start()
    runs = ", ".join(f"{m.run_id} ({m.describe()['detector']})" for m in models.values())
    print(f"serving  {runs} on {service.address}" + (f", alarms on {service.pub_bound}" if service.pub_bound else "")
          + (" (CURVE)" if service.curve else "") + f"; results in {service.results.root}", flush=True)
    run_until_signalled(service)


def run_until_signalled(service: Service) -> None:
    """Serve until SIGTERM or SIGINT, then close every stream (results written) and say so."""
    stopped_by: list[str] = []

    def on_signal(signum, frame):
        stopped_by.append(signal.Signals(signum).name)
        service.stop_requested = True

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGTERM, signal.SIGINT)}
    try:
        service.serve()
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        reason = f"the service stopped ({stopped_by[0] if stopped_by else 'exit'})"
        n = len(service.streams)
        service.stop(reason)
        print(f"stopped  {reason}: {n} open stream(s) closed, results in {service.results.root}", flush=True)


def _check_service_args(opts: dict[str, str]) -> None:
    for key, addr in (("bind", opts.get("bind") or DEFAULT_BIND), ("pub", opts.get("pub"))):
        if addr:
            _check_address(addr, key)
            if not is_local(addr) and not opts.get("curve"):
                raise ConfigError(f"{key}={addr} is not a loopback address: binding it needs authentication; make "
                                  "keys with `python -m framework.serve keygen dir=<folder>` and pass curve=<folder>")
    if opts.get("curve") and not (Path(opts["curve"]) / "server.key_secret").is_file():
        raise ConfigError(f"curve={opts['curve']}: {Path(opts['curve']) / 'server.key_secret'} is missing; make it "
                          f"with `python -m framework.serve keygen dir={opts['curve']}`")
    for key, integer in (("timeout", False), ("checkpoint", False), ("pub_hwm", True), ("max_streams", True),
                         ("max_message", True)):
        _number(opts, key, 1, integer)


if __name__ == "__main__":
    main()
