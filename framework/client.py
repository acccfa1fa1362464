"""A client of the monitor service (framework.serve): one monitoring stream over ZeroMQ.

    from framework.client import MonitorClient

    with MonitorClient("tcp://127.0.0.1:5560") as mon:
        info = mon.open(robot="franka-1")         # the columns each sample must have: info["columns"]
        for t, row in samples:                    # rows of the run's fitted feature
            if mon.update(t, row):                # True while the monitor is in alarm
                print("ALARM", t, mon.over)       # the channels over threshold
        summary = mon.close()                     # counts; the service wrote the stream's results

``update`` is the in-process ``Monitor.update`` over the socket: it sends the sample and
waits for its reply (``timeout`` s); an invalid sample raises
``RemoteInvalidInput`` (an ``InvalidInput``) with the service's message. ``send`` and
``receive`` pipeline samples instead. A stream whose socket went away (a crash, a
network cut) is taken up again by a new client with ``open(resume=<stream id>)``,
which continues at the service's next expected sequence number (``next_seq``);
``reconnect()`` does the same on this client and sends again the samples sent but not
answered. With CURVE (a service bound with ``curve=<folder>``) pass ``server_key`` (the
service's public ``server.key``) and ``client_key`` (this client's ``<name>.key_secret``);
a client the service does not authorise is refused (``Refused``).
"""
from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from framework import wire
from framework.errors import FrameworkError, InvalidInput


class ServiceError(FrameworkError):
    """An ERROR reply of the service: ``code`` (framework.wire.ERROR_CODES) and its message."""

    def __init__(self, code: str, message: str):
        self.code = code
        super().__init__(f"service refused ({code}): {message}")


class RemoteInvalidInput(ServiceError, InvalidInput):
    """A sample the service's monitor refused (InvalidInput there)."""


class ServiceRestarted(ServiceError):
    """The stream was open when the service stopped; the service has restarted since."""


class NoReply(FrameworkError, TimeoutError):
    """No reply within the client's timeout."""


class Refused(FrameworkError, ConnectionError):
    """The service refused the connection (CURVE authentication failed)."""


def _key(value: str | bytes | Path | None, secret: bool) -> tuple[bytes | None, bytes | None]:
    """(public, secret) keys from a key file (zmq.auth certificate) or a Z85 public key."""
    if value is None:
        return None, None
    if isinstance(value, bytes) and len(value) == 40:
        return value, None
    path = Path(value)
    if not path.is_file():
        if isinstance(value, str) and len(value) == 40 and not secret:
            return value.encode(), None
        raise FrameworkError(f"key file {value} does not exist")
    import zmq.auth

    try:
        public, private = zmq.auth.load_certificate(str(path))
    except (OSError, ValueError) as exc:
        raise FrameworkError(f"{path} is not a CURVE key file ({exc})") from None
    if secret and not private:
        raise FrameworkError(f"{path} holds no secret key: pass the client's <name>.key_secret")
    return public, private


class MonitorClient:
    """One stream of the monitor service at ``address`` (a DEALER socket)."""

    def __init__(self, address: str = "tcp://127.0.0.1:5560", timeout: float = 2.0,
                 server_key: str | bytes | Path | None = None, client_key: str | Path | None = None, context=None):
        import zmq

        self.address = address
        self.timeout = float(timeout)
        self._server_key = _key(server_key, secret=False)[0]
        self._client_keys = _key(client_key, secret=True)
        if (self._server_key is None) != (client_key is None):
            raise FrameworkError("CURVE needs both server_key (the service's server.key) and client_key "
                                 "(this client's <name>.key_secret)")
        self._ctx = context or zmq.Context.instance()
        self.sock = None
        self.stream: int | None = None
        self.info: dict[str, Any] = {}
        self.seq = 0
        self.over: list[str] = []  # the channels over threshold at the last alarm
        self.stale = 0  # replies that answered no request waited for (late, after a timeout)
        self._pending: dict[int, bytes] = {}  # sent, not answered: seq -> message
        self._ready = False  # a reply came: the handshake is done, the monitor socket is no longer polled
        self._rcvtimeo = -1
        self._connect()

    # -- connection ------------------------------------------------------------------------
    def _connect(self) -> None:
        import zmq

        sock = self._ctx.socket(zmq.DEALER)
        sock.setsockopt(zmq.LINGER, 0)
        if self._server_key is not None:
            sock.curve_serverkey = self._server_key
            sock.curve_publickey, sock.curve_secretkey = self._client_keys
        self._mon = sock.get_monitor_socket(zmq.EVENT_HANDSHAKE_FAILED_AUTH | zmq.EVENT_HANDSHAKE_FAILED_PROTOCOL
                                            | zmq.EVENT_HANDSHAKE_FAILED_NO_DETAIL)
        sock.connect(self.address)
        self.sock = sock
        self._ready = False
        self._rcvtimeo = -1
        self._poller = zmq.Poller()
        self._poller.register(sock, zmq.POLLIN)
        self._poller.register(self._mon, zmq.POLLIN)

    def disconnect(self) -> None:
        """Close the socket without closing the stream (as a crashed client would)."""
        if self.sock is not None:
            self.sock.disable_monitor()
            self._mon.close(0)
            self.sock.close(0)
            self.sock = None

    def reconnect(self) -> int:
        """A new socket that takes up this client's stream at the service's next expected
        sequence number; the samples sent but not answered from there on are sent again
        (their replies come through ``receive``). Returns the next sequence number."""
        if self.stream is None:
            raise FrameworkError("no stream to resume: open one first")
        sent = self.seq  # the next number this client would send: the resent samples keep theirs
        self.disconnect()
        self._connect()
        nxt = self._resume(self.stream)
        for seq in sorted(self._pending):
            if seq < nxt:
                del self._pending[seq]
            else:
                self.sock.send(self._pending[seq])
        self.seq = max(sent, nxt)
        return nxt

    def _resume(self, stream: int) -> int:
        kind, _, sid, seq, _, body = self._request(wire.pack_json(wire.OPEN, {"resume": stream}), wire.OPENED)
        self.info = wire.json_body(body)
        self.stream = sid
        self.seq = int(self.info["next_seq"])
        return self.seq

    # -- requests --------------------------------------------------------------------------
    def ping(self) -> dict[str, Any]:
        """The service's instance, open streams and runs (waits up to ``timeout``)."""
        return wire.json_body(self._request(wire.pack(wire.PING), wire.PONG)[5])

    def open(self, run_id: str | None = None, robot: str | None = None, max_gap: float | None = None,
             resume: int | None = None) -> dict[str, Any]:
        """Open a stream of run ``run_id`` (None: the service's only run) for ``robot``
        (a name of yours, kept in the results), or take up stream ``resume``. Returns the
        OPENED reply: stream, next_seq, columns, channels, threshold, detector, feature."""
        if resume is not None:
            self._resume(int(resume))
            return self.info
        body = {k: v for k, v in (("run_id", run_id), ("robot", robot), ("max_gap", max_gap)) if v is not None}
        _, _, sid, _, _, reply = self._request(wire.pack_json(wire.OPEN, body), wire.OPENED)
        self.info = wire.json_body(reply)
        self.stream, self.seq = sid, 0
        self._pending.clear()
        return self.info

    @property
    def channels(self) -> list[str]:
        return list(self.info.get("channels") or [])

    def send(self, t: float, x: Sequence[float] | np.ndarray) -> int:
        """Send sample (t, x) without waiting; returns its sequence number."""
        if self.stream is None:
            raise FrameworkError("open a stream before sending samples")
        seq = self.seq
        msg = wire.HEADER.pack(wire.VERSION, wire.SAMPLE, 0, self.stream, seq, float(t)) + _body(x)
        self.sock.send(msg)
        self._pending[seq] = msg
        self.seq = seq + 1
        return seq

    def receive(self, timeout: float | None = None) -> tuple[int, int, int, float, bytes]:
        """The next reply: (type, flags, seq, t, body); NoReply after ``timeout`` s."""
        kind, flags, sid, seq, t, body = self._wait(self.timeout if timeout is None else timeout)
        self._pending.pop(seq, None)
        return kind, flags, seq, t, bytes(body)

    def update(self, t: float, x) -> bool:
        """Send sample (t, x) and wait for its reply: True while the monitor is in alarm
        (``over`` then names the channels over threshold). An ERROR reply raises
        RemoteInvalidInput (an invalid sample), ServiceRestarted or ServiceError."""
        seq = self.send(t, x)
        kind, flags, body = self._answer(seq)
        if flags & wire.FLAG_ALARM:
            names = self.channels
            self.over = [names[i] if i < len(names) else str(i) for i in np.frombuffer(body, "<u2").tolist()]
            return True
        return False

    def enter_phase(self, name: str, t: float) -> None:
        """The skill entered phase ``name`` at ``t`` s (``Monitor.enter_phase``)."""
        seq = self.seq
        msg = wire.pack_json(wire.PHASE, {"name": name}, self.stream or 0, seq, float(t))
        self.sock.send(msg)
        self._pending[seq] = msg
        self.seq = seq + 1
        self._answer(seq)

    def close(self, reason: str | None = None) -> dict[str, Any]:
        """Close the stream; returns the summary the service wrote (counts, latency)."""
        if self.stream is None:
            raise FrameworkError("no stream is open")
        msg = wire.pack_json(wire.CLOSE, {"reason": reason} if reason else {}, self.stream, self.seq)
        summary = wire.json_body(self._request(msg, wire.CLOSED)[5])
        self.stream = None
        self._pending.clear()
        return summary

    def shutdown(self) -> None:
        """Close the socket (the stream stays open at the service until it times out)."""
        self.disconnect()

    def __enter__(self) -> "MonitorClient":
        return self

    def __exit__(self, *exc) -> None:
        try:
            if self.stream is not None and exc[0] is None:
                self.close()
        finally:
            self.disconnect()

    # -- replies ---------------------------------------------------------------------------
    def _answer(self, seq: int) -> tuple[int, int, memoryview]:
        deadline = time.monotonic() + self.timeout
        wait = self.timeout  # the whole timeout first: the socket's receive timeout stays as it is
        while True:
            kind, flags, sid, rseq, _, body = self._wait(wait)
            wait = max(deadline - time.monotonic(), 0.0)
            if sid == self.stream and rseq == seq:
                self._pending.pop(seq, None)
                if kind == wire.ERROR:
                    raise _error(body)
                return kind, flags, body
            if kind == wire.ERROR and sid == 0 and rseq == 0:
                raise _error(body)
            self.stale += 1

    def _request(self, msg: bytes, expected: int):
        self.sock.send(msg)
        deadline = time.monotonic() + self.timeout
        while True:
            reply = self._wait(max(deadline - time.monotonic(), 0.0))
            if reply[0] == expected:
                return reply
            if reply[0] == wire.ERROR:
                raise _error(reply[5])
            self.stale += 1

    def _wait(self, timeout: float):
        import zmq

        if self._ready:  # one blocking receive with a timeout
            ms = max(0, int(math.ceil(timeout * 1000)))
            if ms != self._rcvtimeo:
                self.sock.setsockopt(zmq.RCVTIMEO, ms)
                self._rcvtimeo = ms
            try:
                msg = self.sock.recv()
            except zmq.Again:
                raise NoReply(f"no reply from {self.address} in time (timeout {self.timeout:g} s; is the service "
                              "running?)") from None
            if len(msg) < wire.HEADER_SIZE:
                raise FrameworkError(f"the service sent a message of {len(msg)} bytes, shorter than the header")
            return wire.unpack(msg)[1:]
        return self._wait_handshake(timeout)

    def _wait_handshake(self, timeout: float):
        """The first replies: the socket and its monitor, which reports a refused handshake."""
        from zmq.utils.monitor import recv_monitor_message

        deadline = time.monotonic() + timeout
        while True:
            left = deadline - time.monotonic()
            events = dict(self._poller.poll(max(0, int(left * 1000)) if left > 0 else 0))
            if self._mon in events:
                ev = recv_monitor_message(self._mon)
                raise Refused(f"the service at {self.address} refused the connection: "
                              f"{_EVENTS.get(ev['event'], ev['event'])}"
                              + (" (is server_key the service's key, and client_key's public key in its clients/ "
                                 "folder?)" if self._server_key is not None else
                                 " (the service requires CURVE keys: pass server_key and client_key)"))
            if self.sock in events:
                msg = self.sock.recv()
                self._ready = True
                if len(msg) < wire.HEADER_SIZE:
                    raise FrameworkError(f"the service sent a message of {len(msg)} bytes, shorter than the header")
                return wire.unpack(msg)[1:]
            if left <= 0:
                raise NoReply(f"no reply from {self.address} within {self.timeout:g} s (is the service running"
                              + (", and are the CURVE keys right?)" if self._server_key is not None else "?)"))


_EVENTS = {  # zmq.EVENT_HANDSHAKE_FAILED_NO_DETAIL, _PROTOCOL, _AUTH
    0x0800: "the handshake failed", 0x2000: "handshake protocol error (a client without CURVE keys at a CURVE "
    "service, or CURVE keys at a service without)", 0x4000: "authentication failed (this client's key is not authorised)",
}


def _error(body) -> ServiceError:
    try:
        obj = wire.json_body(body)
        code, message = str(obj.get("code")), str(obj.get("message"))
    except (ValueError, UnicodeDecodeError):
        code, message = "unknown", bytes(body)[:200].decode("utf-8", "replace")
    cls = {"invalid_input": RemoteInvalidInput, "restarted": ServiceRestarted}.get(code, ServiceError)
    return cls(code, message)


def _body(x) -> bytes:
    if type(x) is np.ndarray and x.dtype == np.float64 and x.ndim == 1 and x.flags.c_contiguous:
        return x.tobytes() if wire.LITTLE else x.astype("<f8").tobytes()
    try:
        arr = np.asarray(x, dtype="<f8")
    except (TypeError, ValueError):
        raise InvalidInput(f"invalid input: sample {str(x)[:60]} is not a vector of numbers") from None
    if arr.ndim != 1:
        raise InvalidInput(f"invalid input: sample of shape {arr.shape} is not a vector")
    return np.ascontiguousarray(arr).tobytes()
