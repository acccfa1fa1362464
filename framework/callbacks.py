"""Hydra callbacks. ``SweepRuns`` (on by default, ``conf/config.yaml``) makes a
multirun's parent MLflow run before any job starts and settles its status once all are
done, whatever the launcher (jobs one after another, in joblib processes, on a cluster);
``SweepSummary`` turns a finished multirun into one table and heatmap on the sweep's
parent MLflow run (see framework.tracking.Sweep)."""
from __future__ import annotations

import io
import logging
from pathlib import Path

from hydra.experimental.callback import Callback

log = logging.getLogger(__name__)


class SweepRuns(Callback):
    """The parent run of a multirun, made by the launching process: jobs that start at
    once (``hydra/launcher=joblib``) or on other machines find it (``Sweep.parent_run``)
    rather than each making one. At the end the parent's status is settled from its child
    runs and the failed jobs (``framework.tracking.settle_parent``), and jobs that failed
    in other processes count in the command's exit status."""

    def on_multirun_start(self, config, **kwargs) -> None:
        from framework.tracking import Sweep, open_store

        tracking = config.get("tracking") or {}
        if not tracking.get("enabled", True):
            return
        try:
            mlflow, exp = open_store(tracking.get("uri"), tracking.get("experiment", "framework"))
            Sweep(str(config.hydra.sweep.dir), -1).parent_run(mlflow, exp.experiment_id, _run_name(config))
        except Exception as exc:  # the first job makes it then, as without this callback
            log.warning("could not make the sweep's parent run before its jobs: %s", exc)

    def on_multirun_end(self, config, **kwargs) -> None:
        from framework import cli
        from framework.tracking import PARENT_MARKER, failed_jobs, settle_parent

        seen = {job for job, _ in cli._FAILED_JOBS}
        for d in failed_jobs(config.hydra.sweep.dir):  # jobs of other processes
            if d.get("job") not in seen:
                cli._FAILED_JOBS.append((d.get("job"), bool(d.get("mistake", True))))
        marker = Path(config.hydra.sweep.dir) / PARENT_MARKER
        if not marker.exists():
            return
        import mlflow

        uri = (config.get("tracking") or {}).get("uri")
        client = mlflow.tracking.MlflowClient(tracking_uri=uri) if uri else mlflow.tracking.MlflowClient()
        try:
            settle_parent(client, marker.read_text().strip(), config.hydra.sweep.dir)
        except Exception as exc:
            log.warning("could not settle the sweep's parent run: %s", exc)


def _run_name(config) -> str | None:
    """The run name the sweep's protocol gives (the parent is named after it)."""
    try:
        from framework.experiment import Context

        ctx = Context(config)
        protocol = ctx.build("protocol")
        protocol.check(ctx)  # run_name may need what check resolved (the plugins' names)
        return protocol.run_name()
    except Exception:
        return None


class SweepSummary(Callback):
    """After a multirun, pivot ``metric`` of the child runs by the swept parameters:
    a CSV for any number of them, a heatmap for two."""

    def __init__(self, metric: str = "false_alarms"):
        self.metric = metric

    def on_multirun_end(self, config, **kwargs) -> None:
        marker = Path(config.hydra.sweep.dir) / "mlflow_parent_run"
        if not marker.exists():
            return  # tracking off, or no job ran
        import mlflow

        uri = config.get("tracking", {}).get("uri")
        client = mlflow.tracking.MlflowClient(tracking_uri=uri) if uri else mlflow.tracking.MlflowClient()
        parent = marker.read_text().strip()
        exp = client.get_run(parent).info.experiment_id
        children = client.search_runs([exp], filter_string=f"tags.mlflow.parentRunId = '{parent}'")
        keys = [str(k) for k in config.hydra.sweeper.params] if config.hydra.sweeper.get("params") else []
        rows = []
        for run in children:
            if self.metric in run.data.metrics:
                rows.append(([run.data.params.get(k) for k in keys], run.data.metrics[self.metric]))
        if not rows:
            return
        buf = io.StringIO()
        buf.write(",".join(keys + [self.metric]) + "\n")
        for values, m in sorted(rows, key=lambda r: [float(v) for v in r[0]]):
            buf.write(",".join(list(map(str, values)) + [f"{m:.6g}"]) + "\n")
        client.log_text(parent, buf.getvalue(), f"results/sweep_{self.metric}.csv")
        if len(keys) == 2:
            client.log_figure(parent, _heatmap(rows, keys, self.metric), f"figures/sweep_{self.metric}.png")
        log.info("sweep summary of %d runs logged to parent run %s", len(rows), parent)


def _heatmap(rows, keys, metric):
    import numpy as np

    from framework.plotting import heatmap_figure

    ys = sorted({float(v[0]) for v, _ in rows})
    xs = sorted({float(v[1]) for v, _ in rows})
    grid = np.full((len(ys), len(xs)), np.nan)
    for (a, b), m in rows:
        grid[ys.index(float(a)), xs.index(float(b))] = m
    return heatmap_figure(grid, ys, xs, keys[0], keys[1], f"sweep: {metric} over {keys[0]} × {keys[1]}, "
                          f"{len(rows)} runs", fmt="{:.3g}", colorbar_label=metric)
