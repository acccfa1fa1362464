"""The monitor service under load: N robot processes each stream one TPEM stream at
1 kHz to ``python -m framework.serve`` on loopback for S seconds, sending on schedule
and taking the replies as they come.

Figures: end-to-end latency from send to reply (median, p99, p99.9, max over every
sample of every stream), samples lost (no reply 1 s after the last send) and reordered
(a reply whose sequence number is not above the previous reply's; the service itself
refuses gaps and duplicates), error replies, samples sent more than a period after
their due time, the service's
own per-sample time (its results files), and the CPU time of the service and of the
clients. Then a sweep: the largest number of 1 kHz streams whose p99 stays <= 1 ms.

Targets (issue 19): 8 streams x 1 kHz x 60 s, nothing lost or reordered, median
<= 200 us, p99 <= 1 ms on 2 cores.

Run: python benchmarks/bench_serve.py [--streams 8] [--seconds 60] [--sweep 1,2,4,8,12,16,24,32]
     [--sweep-seconds 10]       (a short check: --seconds 10 --sweep "")
"""
from __future__ import annotations

import argparse
import csv
import json
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve()
REPO = HERE.parent.parent


# ---------------------------------------------------------------------------------------
# one robot: a client process
# ---------------------------------------------------------------------------------------
def client_main(args) -> None:
    """Robots ``index`` .. ``index + count - 1``: each opens its own stream on its own
    connection (a DEALER socket), then sends a sample every period on schedule (not
    waiting for replies, as a controller's cycle would not) and takes each reply as it
    comes, recording send-to-reply time by sequence number. The robots of one process
    take turns within the period (robot j of N is due j/N of a period after robot 0);
    waiting is one select() on every socket's file descriptor, with a sub-millisecond
    timeout up to the next send."""
    import select

    import zmq

    from framework import wire
    from framework.client import MonitorClient

    rows = np.load(args.data)
    n = int(args.seconds * args.rate)
    rows = np.ascontiguousarray(rows[:n], "<f8")
    period = 1.0 / args.rate
    robots = list(range(args.index, args.index + args.count))
    clients = [MonitorClient(args.client, timeout=30.0) for _ in robots]  # starting up on a loaded machine
    sids = [c.open(robot=f"bench-{j}")["stream"] for c, j in zip(clients, robots)]
    socks = [c.sock for c in clients]
    fds = [s.getsockopt(zmq.FD) for s in socks]
    print("ready", flush=True)
    start = float(sys.stdin.readline())  # the same start for every robot
    offsets = [period * j / args.of for j in robots]  # staggered within a period
    m = len(robots)
    sent = np.full((m, n), np.nan)
    lat = np.full((m, n), np.nan)
    late = [0] * m
    reordered = [0] * m
    alarms = [0] * m
    errors = [0] * m
    last_seq = [-1] * m
    clock = time.perf_counter
    pack, head, unpack = wire.HEADER.pack, wire.VERSION, wire.HEADER.unpack_from
    events, pollin, noblock, ok_kind = zmq.EVENTS, zmq.POLLIN, zmq.NOBLOCK, wire.OK
    sample_kind = wire.SAMPLE
    c0 = os.times()
    # the schedule: send k goes to robot k % m, its sample k // m
    total = n * m
    k = 0
    grace = None
    done = 0
    while True:
        for r in range(m):  # every reply there is
            sock = socks[r]
            while sock.getsockopt(events) & pollin:
                msg = sock.recv(noblock)
                now = clock()
                _, kind, flags, rsid, seq, _ = unpack(msg)
                if kind != ok_kind or rsid != sids[r]:
                    errors[r] += 1
                    continue
                if seq <= last_seq[r]:
                    reordered[r] += 1
                else:
                    last_seq[r] = seq
                    done += seq == n - 1
                lat[r, seq] = now - sent[r, seq]
                alarms[r] += flags & 1
        now = clock()
        if k < total:
            r, i = k % m, k // m
            due = start + offsets[r] + i * period
            if now >= due:
                if now - due > period:
                    late[r] += 1
                socks[r].send(pack(head, sample_kind, 0, sids[r], i, i * period) + rows[i].tobytes(), noblock)
                sent[r, i] = clock()
                k += 1
                continue
            select.select(fds, [], [], due - now)
        else:
            if grace is None:
                grace = now + 1.0  # a reply not back 1 s after the last send counts as lost
            if now >= grace or done == m:
                break
            select.select(fds, [], [], min(grace - now, 0.01))
    c1 = os.times()
    cpu = (c1.user - c0.user) + (c1.system - c0.system)
    wall = clock() - start
    for r, (client, j) in enumerate(zip(clients, robots)):
        client.timeout = 600.0  # a service that fell behind answers CLOSE after its backlog
        summary = client.close()
        client.disconnect()
        res = f"{args.result}-{j}"
        np.save(res + ".npy", lat[r])
        Path(res + ".json").write_text(json.dumps({
            "late": late[r], "lost": int(np.isnan(lat[r]).sum()), "reordered": reordered[r], "errors": errors[r],
            "alarms": int(alarms[r]), "stream": summary["stream"], "service_samples": summary["samples"],
            "service_refused": summary["refused"], "cpu_s": cpu / m, "wall_s": wall}))


# ---------------------------------------------------------------------------------------
# the baseline: a ZeroMQ echo that answers like the service, without a monitor
# ---------------------------------------------------------------------------------------
def echo_main(address: str) -> None:
    """Answers OPEN, SAMPLE and CLOSE as the service does (same sockets, same wire
    format), doing nothing else: what the machine and pyzmq cost by themselves."""
    import zmq

    from framework import wire

    ctx = zmq.Context()
    router = ctx.socket(zmq.ROUTER)
    router.bind(address)
    print("serving  echo", flush=True)
    counts, nxt = {}, 0
    unpack, pack, ok = wire.HEADER.unpack_from, wire.HEADER.pack, wire.OK
    while True:
        ident, msg = router.recv_multipart()
        _, kind, _, sid, seq, t = unpack(msg)
        if kind == wire.SAMPLE:
            counts[sid] += 1
            router.send_multipart([ident, pack(1, ok, 0, sid, seq, t)])
        elif kind == wire.OPEN:
            nxt += 1
            counts[nxt] = 0
            router.send_multipart([ident, wire.pack_json(wire.OPENED, {"stream": nxt, "next_seq": 0}, nxt)])
        elif kind == wire.CLOSE:
            router.send_multipart([ident, wire.pack_json(wire.CLOSED, {"stream": sid, "samples": counts[sid],
                                                                       "refused": 0}, sid, seq)])


# ---------------------------------------------------------------------------------------
# the bench
# ---------------------------------------------------------------------------------------
def _cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def floor(addr: str, echo_pid: int, row: np.ndarray, n: int = 5000) -> None:
    """The transport's floor: one sample at a time (send, wait for the reply) to the echo,
    nothing else running: the round trip and the CPU it costs each side."""
    import zmq

    from framework import wire

    sock = zmq.Context.instance().socket(zmq.DEALER)
    sock.setsockopt(zmq.LINGER, 0)
    sock.connect(addr)
    sock.send(wire.pack_json(wire.OPEN, {}))
    sid = wire.unpack(sock.recv())[3]
    body = np.ascontiguousarray(row, "<f8").tobytes()
    rtt = np.empty(n)
    c0, e0 = os.times(), _cpu_s(echo_pid)
    clock = time.perf_counter
    for i in range(n):
        t0 = clock()
        sock.send(wire.HEADER.pack(wire.VERSION, wire.SAMPLE, 0, sid, i, i * 1e-3) + body)
        sock.recv()
        rtt[i] = clock() - t0
    c1, e1 = os.times(), _cpu_s(echo_pid)
    sock.close(0)
    mine = ((c1.user - c0.user) + (c1.system - c0.system)) / n * 1e6
    print(f"transport floor: one sample at a time to the echo, {n} round trips: median {np.median(rtt) * 1e6:.0f} us, "
          f"p99 {np.percentile(rtt, 99) * 1e6:.0f} us; CPU a round trip: client {mine:.0f} us, echo "
          f"{(e1 - e0) / n * 1e6:.0f} us (ZeroMQ's I/O thread on each side included)")


def _address(transport: str, work: Path, name: str) -> str:
    return f"tcp://127.0.0.1:{_free_port()}" if transport == "tcp" else f"ipc://{work / name}.sock"


def phase(addr: str, data: Path, n: int, seconds: float, rate: float, work: Path, service_pid: int,
          processes: int) -> dict:
    """n robots streaming for ``seconds`` from ``processes`` client processes (0: one
    process a robot); pooled figures."""
    procs = []
    processes = n if processes <= 0 else min(processes, n)
    split = np.array_split(np.arange(n), processes)
    for part in split:
        res = work / f"client-{n}"
        procs.append(subprocess.Popen(
            [sys.executable, str(HERE), "--client", addr, "--index", str(part[0]), "--count", str(len(part)),
             "--of", str(n), "--data", str(data), "--seconds", str(seconds), "--rate", str(rate), "--result", str(res)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env={**os.environ, "PYTHONPATH": str(REPO)}))
    for p in procs:
        line = p.stdout.readline().strip()
        if line != "ready":
            raise SystemExit(f"a client did not start: {line!r}")
    load0, cpu0 = os.getloadavg()[0], _cpu_s(service_pid)
    start = time.perf_counter() + 0.5  # perf_counter is CLOCK_MONOTONIC: one clock for every process
    for p in procs:
        p.stdin.write(f"{start!r}\n")
        p.stdin.flush()
    for p in procs:
        p.wait()
    cpu1, load1 = _cpu_s(service_pid), os.getloadavg()[0]
    lat, info = [], []
    for p in procs:
        if p.returncode != 0:
            raise SystemExit(f"a client failed (exit {p.returncode})")
    for j in range(n):
        res = f"{work / f'client-{n}'}-{j}"
        lat.append(np.load(res + ".npy"))
        info.append(json.loads(Path(res + ".json").read_text()))
    allv = np.concatenate(lat)
    ok = allv[np.isfinite(allv)] * 1e6
    per_stream_p99 = [float(np.nanpercentile(v * 1e6, 99)) for v in lat]
    return {
        "streams": n, "processes": processes, "seconds": seconds, "samples": int(allv.size), "answered": int(ok.size),
        "median_us": float(np.median(ok)), "p99_us": float(np.percentile(ok, 99)),
        "p999_us": float(np.percentile(ok, 99.9)), "max_us": float(ok.max()),
        "worst_stream_p99_us": max(per_stream_p99),
        "lost": sum(i["lost"] for i in info), "reordered": sum(i["reordered"] for i in info),
        "errors": sum(i["errors"] for i in info),
        "late": sum(i["late"] for i in info), "alarms": sum(i["alarms"] for i in info),
        "service_samples": sum(i["service_samples"] for i in info),
        "service_refused": sum(i["service_refused"] for i in info),
        "streams_ids": [i["stream"] for i in info],
        "service_cpu_s": cpu1 - cpu0, "clients_cpu_s": sum(i["cpu_s"] for i in info),
        "load_before": load0, "load_after": load1, "wall_s": max(i["wall_s"] for i in info),
    }


def service_side(results: Path | None, ids: list[int]) -> dict | None:
    if results is None:
        return None
    rows = {int(r["stream"]): r for r in csv.DictReader((results / "streams.csv").open())}
    med = [float(rows[i]["latency_median_us"]) for i in ids]
    p99 = [float(rows[i]["latency_p99_us"]) for i in ids]
    return {"median_us": float(np.median(med)), "p99_us_worst": max(p99)}


def report(r: dict, side: dict) -> None:
    rate = r["samples"] / r["streams"] / r["wall_s"]
    print(f"{r['streams']} streams x 1 kHz x {r['seconds']:g} s from {r['processes']} client process(es): "
          f"{r['samples']} samples in {r['wall_s']:.1f} s "
          f"({rate:.0f} Hz a stream achieved), "
          f"{r['answered']} answered within 1 s of the last send (lost {r['lost']}), processed by the service "
          f"{r['service_samples']}, reordered {r['reordered']}, error replies {r['errors']}, "
          f"sent late (> 1 period) {r['late']}, in alarm {r['alarms']}")
    print(f"  send -> reply   median {r['median_us']:.0f} us   p99 {r['p99_us']:.0f} us   p99.9 {r['p999_us']:.0f} us"
          f"   max {r['max_us']:.0f} us   (worst stream's p99 {r['worst_stream_p99_us']:.0f} us)")
    if side:
        print(f"  in the service  median {side['median_us']:.0f} us   p99 (worst stream) {side['p99_us_worst']:.0f} us "
              f"(recv to reply sent, 1 us bins)")
    per = 1e6 / r["samples"]
    print(f"  CPU             service {r['service_cpu_s']:.1f} s ({100 * r['service_cpu_s'] / r['wall_s']:.0f} % of "
          f"a core, {r['service_cpu_s'] * per:.0f} us a sample), clients {r['clients_cpu_s']:.1f} s "
          f"({r['clients_cpu_s'] * per:.0f} us a sample); load average {r['load_before']:.1f} -> {r['load_after']:.1f} "
          f"on {os.cpu_count()} CPUs")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--streams", type=int, default=8)
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--rate", type=float, default=1000.0)
    ap.add_argument("--sweep", default="1,2,4,8,12,16,24,32", help="stream counts to try, ascending ('' for none)")
    ap.add_argument("--sweep-seconds", type=float, default=10.0)
    ap.add_argument("--no-echo", action="store_true", help="skip the baseline of a ZeroMQ echo without a monitor")
    ap.add_argument("--echo-server")
    ap.add_argument("--client")
    ap.add_argument("--processes", type=int, default=2,
                    help="client processes the robots are spread over (0: one a robot); default 2")
    ap.add_argument("--transport", choices=("tcp", "ipc"), default="tcp",
                    help="tcp on loopback (default) or ipc (a Unix socket in the work folder)")
    ap.add_argument("--index", type=int)
    ap.add_argument("--count", type=int, default=1)
    ap.add_argument("--of", type=int)
    ap.add_argument("--data")
    ap.add_argument("--result")
    args = ap.parse_args()
    if args.client:
        return client_main(args)
    if args.echo_server:
        return echo_main(args.echo_server)

    from framework import models
    from framework.testing import synthetic_sequences
    from plugins.detectors.tpem import TPEM

    longest = max([args.seconds, args.sweep_seconds])
    work = Path(tempfile.mkdtemp(prefix="bench_serve_"))
    train = synthetic_sequences(12, seed=1, length=longest, period=1.0 / args.rate)
    det = TPEM().fit(train)
    (work / "model").mkdir()
    models.save(det, "detector", work / "model", "detector")
    test = synthetic_sequences(1, seed=2, length=longest * 1.15, period=1.0 / args.rate)[0]
    np.save(work / "rows.npy", test.values)
    print(f"TPEM fitted on 12 synthetic sequences of {longest:g} s at {args.rate:g} Hz ({len(det.columns_)} columns, "
          f"{len(det.channels_)} channels, {det.n_segments_} segments); work folder {work}")
    if not args.no_echo:  # the same load against an echo: what the machine and pyzmq cost alone
        addr = _address(args.transport, work, "echo")
        echo = subprocess.Popen([sys.executable, str(HERE), "--echo-server", addr], stdout=subprocess.PIPE, text=True,
                                env={**os.environ, "PYTHONPATH": str(REPO)})
        echo.stdout.readline()
        try:
            floor(addr, echo.pid, np.load(work / "rows.npy")[0])
            print("baseline: a pyzmq ROUTER echo answering like the service, no monitor")
            r = phase(addr, work / "rows.npy", args.streams, min(args.seconds, 10.0), args.rate, work, echo.pid,
                      args.processes)
            report(r, None)
        finally:
            echo.kill()
            echo.wait()
    addr = _address(args.transport, work, "service")
    service = subprocess.Popen([sys.executable, "-m", "framework.serve", f"model={work / 'model'}", f"bind={addr}",
                                f"out={work / 'results'}", "timeout=60"], stdout=subprocess.PIPE, text=True,
                               env={**os.environ, "PYTHONPATH": str(REPO)})
    line = service.stdout.readline()
    if not line.startswith("serving"):
        raise SystemExit(f"the service did not start: {line!r}")
    print(line.strip())
    try:
        r = phase(addr, work / "rows.npy", args.streams, args.seconds, args.rate, work, service.pid, args.processes)
        report(r, service_side(work / "results", r["streams_ids"]))
        sweep = [int(s) for s in args.sweep.split(",") if s.strip()]
        best = None
        for n in sweep:
            r = phase(addr, work / "rows.npy", n, args.sweep_seconds, args.rate, work, service.pid, args.processes)
            report(r, service_side(work / "results", r["streams_ids"]))
            if r["p99_us"] <= 1000 and r["lost"] == 0 and r["reordered"] == 0 and r["errors"] == 0:
                best = n
            else:
                break
        if sweep:
            print(f"largest number of 1 kHz streams with p99 <= 1 ms (of {sweep}, {args.sweep_seconds:g} s each): "
                  f"{best if best is not None else 'none of them'}")
    finally:
        service.terminate()
        service.wait(30)


if __name__ == "__main__":
    main()
