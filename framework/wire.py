"""The wire format of the monitor service (framework.serve, framework.client; docs/serve.md).

Every message is one ZeroMQ frame: a 24-byte little-endian header, then a body::

    offset size  type  field
    0      1     u8    version   (1)
    1      1     u8    type      (OPEN, SAMPLE, PHASE, CLOSE, PING; replies OPENED, OK, ERROR, CLOSED, PONG)
    2      2     u16   flags     (replies: bit 0 ALARM, the sample is in alarm)
    4      4     u32   stream    (the id the service gave in OPENED; 0 in OPEN and PING)
    8      8     u64   seq       (the stream's sequence number: 0, 1, 2, ... over SAMPLE and PHASE)
    16     8     f64   t         (the sample's time stamp, s; PHASE: the phase's start)

Bodies: SAMPLE the sample as raw little-endian float64 values (the run's feature row);
an OK reply with ALARM the indices (little-endian u16) of the channels over threshold;
every other body is a UTF-8 JSON object (OPEN, PHASE, CLOSE, OPENED, ERROR, CLOSED),
or empty. A reply carries the stream, seq and t of its request.
"""
from __future__ import annotations

import json
import struct
import sys
from typing import Any

HEADER = struct.Struct("<BBHIQd")
HEADER_SIZE = HEADER.size  # 24
VERSION = 1

# requests
OPEN, SAMPLE, PHASE, CLOSE, PING = 1, 2, 3, 4, 5
# replies
OPENED, OK, ERROR, CLOSED, PONG = 17, 18, 19, 20, 21
# published on the alarm PUB socket (topic frame b"alarm"): one per sample in alarm
ALARM = 22

NAMES = {OPEN: "OPEN", SAMPLE: "SAMPLE", PHASE: "PHASE", CLOSE: "CLOSE", PING: "PING", OPENED: "OPENED", OK: "OK",
         ERROR: "ERROR", CLOSED: "CLOSED", PONG: "PONG", ALARM: "ALARM"}
REQUESTS = (OPEN, SAMPLE, PHASE, CLOSE, PING)

FLAG_ALARM = 1

#: the PUB socket's topic of alarm messages
ALARM_TOPIC = b"alarm"

#: error codes an ERROR reply's JSON names (``{"code": ..., "message": ...}``)
ERROR_CODES = ("truncated", "oversized", "bad_version", "unknown_type", "bad_json", "bad_open", "unknown_run",
               "unknown_stream", "closed_stream", "restarted", "too_many_streams", "gap", "duplicate", "superseded",
               "invalid_input", "bad_phase", "internal")

LITTLE = sys.byteorder == "little"


def pack(kind: int, stream: int = 0, seq: int = 0, t: float = 0.0, body: bytes = b"", flags: int = 0) -> bytes:
    return HEADER.pack(VERSION, kind, flags, stream, seq, t) + body


def pack_json(kind: int, obj: dict[str, Any], stream: int = 0, seq: int = 0, t: float = 0.0, flags: int = 0) -> bytes:
    return pack(kind, stream, seq, t, json.dumps(obj, separators=(",", ":")).encode(), flags)


def unpack(msg: bytes) -> tuple[int, int, int, int, int, float, memoryview]:
    """(version, type, flags, stream, seq, t, body); the caller checks the length first."""
    version, kind, flags, stream, seq, t = HEADER.unpack_from(msg)
    return version, kind, flags, stream, seq, t, memoryview(msg)[HEADER_SIZE:]


def json_body(body) -> dict[str, Any]:
    """A JSON object body ({} for an empty one); ValueError where it is not one."""
    if len(body) == 0:
        return {}
    obj = json.loads(bytes(body).decode("utf-8"))
    if not isinstance(obj, dict):
        raise ValueError(f"the body is a JSON {type(obj).__name__}, not an object")
    return obj
