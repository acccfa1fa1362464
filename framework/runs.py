"""``python -m framework.runs stale [--uri URI] [--dry-run]``: list the MLflow runs left
RUNNING and mark those whose process died FAILED.

A run carries the PID, host and start time of the process that runs it
(framework.tracking.process_tags). A RUNNING run of this host whose process is gone, or
whose PID now belongs to another process (a different start time), is stale: it is
marked FAILED with the reason "process <pid> on <host> ended without closing the run".
No heartbeat is kept, so a RUNNING run of another host is listed but never judged from
here (run the command on that host). Every run start does the same marking
(framework.tracking.tracked_run); this command does it on demand.
"""
from __future__ import annotations

import argparse
import socket
import sys
from pathlib import Path

from framework import tracking


def stale(uri: str | None, dry_run: bool = False) -> list[str]:
    """One line per RUNNING run of the store at ``uri`` (default: $MLFLOW_TRACKING_URI,
    else ./mlflow.db), marking the stale ones FAILED unless ``dry_run``."""
    mlflow = tracking._mlflow()
    if uri:
        mlflow.set_tracking_uri(uri)
    uri = mlflow.get_tracking_uri()
    if uri.startswith("sqlite:///") and not Path(uri[len("sqlite:///"):]).exists():
        raise FileNotFoundError(f"no tracking store at {uri}")  # MLflow would create an empty one
    client = mlflow.tracking.MlflowClient()
    lines = []
    for run in tracking.running_runs(client):
        tags = run.data.tags
        name = f"{run.info.run_id} ({run.info.run_name or 'unnamed'})"
        reason = tracking.stale_reason(run)
        if reason:
            if not dry_run:
                tracking.end_run(client, run.info.run_id, "FAILED", reason)
            lines.append(f"{name}: stale, {reason}: {'would be marked' if dry_run else 'marked'} FAILED")
        elif tracking.PID_TAG not in tags:
            lines.append(f"{name}: RUNNING, no process tags: left alone")
        elif tags.get(tracking.HOST_TAG) != socket.gethostname():
            lines.append(f"{name}: RUNNING on host {tags.get(tracking.HOST_TAG)}: not checked from here")
        else:
            lines.append(f"{name}: RUNNING, process {tags[tracking.PID_TAG]} alive")
    return lines


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m framework.runs", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("stale", help="list RUNNING runs, mark those whose process died FAILED")
    p.add_argument("--uri", help="tracking store (default: $MLFLOW_TRACKING_URI, else sqlite:///mlflow.db)")
    p.add_argument("--dry-run", action="store_true", help="list only, change nothing")
    args = parser.parse_args(argv)
    try:
        lines = stale(args.uri, args.dry_run)
    except FileNotFoundError as exc:
        print(f"error: {exc}; give one with --uri or MLFLOW_TRACKING_URI", file=sys.stderr)
        sys.exit(2)
    except Exception as exc:  # a store that cannot be opened
        print(f"error: cannot read the tracking store: {tracking.one_line(exc)}", file=sys.stderr)
        sys.exit(2)
    print("\n".join(lines) if lines else "no RUNNING runs")


if __name__ == "__main__":
    main()
