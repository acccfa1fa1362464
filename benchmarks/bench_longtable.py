"""Reading one large table holding many trials (dataset ``recorded`` with
``trial_column``): peak memory against the file's size, and read throughput.

Generates, in a scratch folder (never the repository), a Parquet file of about
``--parquet-gb`` GB and a CSV of about ``--csv-mb`` MB in the shape of public robot
anomaly data sets: 137 columns (time, sample, anomaly, category, setting, action, then
131 float32 per-joint and system signals), trials of ``--rows-per-trial`` rows one after
another, each on its own clock. Each read runs in a fresh process, so its peak RSS
(``resource.getrusage``) is its own:

- ``recorded`` reading two signals (motor torques and joint positions, 14 columns) and
  every one of the 131 signal columns (globs), through ``Recorded.load()``: Trials out;
- for comparison, ``pandas.read_parquet`` / ``pandas.read_csv`` of the whole file at once.

Printed per read: wall time, MB/s of the file, rows/s, the RSS before reading (imports
done), the peak RSS, and the bytes of the trials' arrays (what any reader must hold).

    python benchmarks/bench_longtable.py                     # ~1 GB Parquet, ~200 MB CSV
    python benchmarks/bench_longtable.py --parquet-gb 0.02 --csv-mb 5   # a quick check
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
JOINT_QUANTITIES = ("target_position", "target_velocity", "target_acceleration", "target_torque", "computed_inertia",
                    "computed_torque", "motor_position", "motor_velocity", "joint_position", "joint_velocity",
                    "motor_torque", "torque_sensor_a", "torque_sensor_b", "motor_iq", "motor_id", "power_motor_el",
                    "power_motor_mech", "power_load_mech")
SYSTEM = ("system_current", "system_voltage", "system_temperature", "power_supply_current", "power_supply_voltage")
SIGNALS = [f"{q}_{j}" for q in JOINT_QUANTITIES for j in range(1, 8)] + list(SYSTEM)  # 126 + 5 = 131
COLUMNS = ["time", "sample", "anomaly", "category", "setting", "action"] + SIGNALS  # 137


def block(rng, first_trial: int, n_trials: int, rows: int):
    """A pandas frame of ``n_trials`` trials of ``rows`` rows each, ids from ``first_trial``."""
    import pandas as pd

    n = n_trials * rows
    ids = np.repeat(np.arange(first_trial, first_trial + n_trials), rows)
    kind = np.where(ids % 3 == 0, ids % 12 + 1, 0)
    d = {"time": np.tile(np.arange(rows) * 0.01, n_trials), "sample": ids, "anomaly": kind > 0, "category": kind,
         "setting": ids % 4, "action": np.tile(np.repeat(np.arange(8), -(-rows // 8))[:rows], n_trials)}
    values = rng.standard_normal((n, len(SIGNALS)), dtype=np.float32)
    d.update({c: values[:, k] for k, c in enumerate(SIGNALS)})
    return pd.DataFrame(d)


def generate(folder: Path, parquet_bytes: float, csv_bytes: float, rows: int, seed: int = 0) -> tuple[Path, Path]:
    import pyarrow as pa
    import pyarrow.parquet as pq

    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    pq_path, csv_path = folder / "longtable.parquet", folder / "longtable.csv"
    # trials per row group: 100 000 rows (about 55 MB) a group, fewer in a small file
    per_block = max(1, min(100_000, int(parquet_bytes / 550 / 4)) // rows)
    per_chunk = max(1, min(25_000, int(csv_bytes / 1400 / 4)) // rows)  # trials per CSV chunk written
    if not pq_path.exists() or abs(pq_path.stat().st_size - parquet_bytes) > 0.1 * parquet_bytes:
        tmp = pq_path.with_suffix(".tmp")
        writer, trial, written = None, 0, 0
        while written < parquet_bytes:  # one row group at a time: the file is never in memory whole
            table = pa.Table.from_pandas(block(rng, trial, per_block, rows), preserve_index=False)
            writer = writer or pq.ParquetWriter(tmp, table.schema)
            writer.write_table(table)
            trial += per_block
            written = tmp.stat().st_size
        writer.close()
        tmp.replace(pq_path)
    if not csv_path.exists() or abs(csv_path.stat().st_size - csv_bytes) > 0.1 * csv_bytes:
        tmp = csv_path.with_suffix(".tmp")
        trial = 0
        with open(tmp, "w") as fh:
            while fh.tell() < csv_bytes:
                block(rng, trial, per_chunk, rows).to_csv(fh, index=False, header=trial == 0, float_format="%.6g")
                trial += per_chunk
        tmp.replace(csv_path)
    return pq_path, csv_path


def _rss_now() -> int:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024
    return 0


def child(kind: str, path: str, signals: str) -> None:
    """One read in this process; prints a JSON line of its figures."""
    import pandas as pd  # noqa: F401  (imported before the baseline RSS, as the reader needs it)
    import pyarrow.parquet  # noqa: F401

    sys.path.insert(0, str(ROOT))
    from plugins.datasets.recorded import Recorded

    before = _rss_now()
    t0 = time.perf_counter()
    if kind == "recorded":
        columns = ({"tau": "motor_torque_*", "q": "joint_position_*"} if signals == "two"
                   else {"all": "*"})
        ds = Recorded(path=path, trial_column="sample", label_column="anomaly",
                      label_values={False: "success", True: "failure"}, kind_column="category",
                      phase_column="action", meta_columns=["setting"], columns=columns)
        ds.plugin_name = "recorded"
        trials = ds.load()
        n_rows = sum(len(tr.t) for tr in trials)
        out_bytes = sum(tr.t.nbytes + sum(v.nbytes for v in tr.signals.values()) for tr in trials)
        extra = {"trials": len(trials), "skipped": len(ds.skipped_)}
    else:
        import pandas as pd

        df = pd.read_parquet(path) if path.endswith(".parquet") else pd.read_csv(path)
        n_rows, out_bytes, extra = len(df), int(df.memory_usage(deep=False).sum()), {}
    wall = time.perf_counter() - t0
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    print(json.dumps({"wall": wall, "rows": n_rows, "before": before, "peak": peak, "out": out_bytes, **extra}))


def run(kind: str, path: Path, signals: str = "") -> dict:
    env = dict(os.environ, OMP_NUM_THREADS="1")
    r = subprocess.run([sys.executable, __file__, "--child", kind, str(path), signals or "-"], capture_output=True,
                       text=True, env=env)
    if r.returncode != 0:
        raise SystemExit(f"{kind} {path.name} failed:\n{r.stderr[-3000:]}")
    return json.loads(r.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--parquet-gb", type=float, default=1.0)
    ap.add_argument("--csv-mb", type=float, default=200.0)
    ap.add_argument("--rows-per-trial", type=int, default=1000)
    ap.add_argument("--folder", default="/tmp/bench_longtable")
    ap.add_argument("--no-baseline", action="store_true", help="skip the whole-file pandas reads")
    ap.add_argument("--child", nargs=3, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        child(*a.child)
        return
    if str(Path(a.folder).resolve()).startswith(str(ROOT)):
        raise SystemExit("--folder must be outside the repository")
    t0 = time.perf_counter()
    pq_path, csv_path = generate(Path(a.folder), a.parquet_gb * 1e9, a.csv_mb * 1e6, a.rows_per_trial)
    print(f"files in {a.folder} ({time.perf_counter() - t0:.0f} s to make or find): "
          f"{pq_path.name} {pq_path.stat().st_size / 1e6:.0f} MB, {csv_path.name} {csv_path.stat().st_size / 1e6:.0f} MB; "
          f"{len(COLUMNS)} columns, {a.rows_per_trial} rows a trial")
    mb = 1e6
    print(f"{'read':44s} {'wall s':>7s} {'MB/s':>6s} {'rows/s':>9s} {'RSS before':>10s} {'peak RSS':>9s} "
          f"{'peak-before':>11s} {'arrays out':>10s}  (MB)")
    reads = [("recorded", pq_path, "two"), ("recorded", pq_path, "all"), ("recorded", csv_path, "two"),
             ("recorded", csv_path, "all")]
    if not a.no_baseline:
        reads += [("pandas", pq_path, ""), ("pandas", csv_path, "")]
    for kind, path, signals in reads:
        r = run(kind, path, signals)
        size = path.stat().st_size
        what = (f"recorded {path.suffix[1:]}, {'2 signals (14 columns)' if signals == 'two' else 'all 131 signals'}"
                if kind == "recorded" else f"pandas whole {path.suffix[1:]} (137 columns)")
        trials = f", {r['trials']} trials" if "trials" in r else ""
        print(f"{what + trials:44s} {r['wall']:7.1f} {size / mb / r['wall']:6.0f} {r['rows'] / r['wall']:9.0f} "
              f"{r['before'] / mb:10.0f} {r['peak'] / mb:9.0f} {(r['peak'] - r['before']) / mb:11.0f} "
              f"{r['out'] / mb:10.0f}")
    print(f"(file sizes: parquet {pq_path.stat().st_size / mb:.0f} MB, csv {csv_path.stat().st_size / mb:.0f} MB; "
          f"cores: {os.cpu_count()}, load average {os.getloadavg()[0]:.1f})")


if __name__ == "__main__":
    main()
