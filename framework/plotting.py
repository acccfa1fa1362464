"""Figures that are part of a result: the confusion matrix (of every protocol), TPEM's hose,
a labelled heat map of rows over time (e.g. CITR's task fingerprints) and panels of
overlaid histograms (e.g. CITR's per-class accuracies over rotations, the paper's Fig. 7)
and panels of line plots (training curves, ROC curves, signals over time: Softbot's
Fig. 6 to 8)."""
from __future__ import annotations

from typing import Sequence

import matplotlib

matplotlib.use("Agg")  # files only; no display on the machines this runs on
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from framework.evaluation import VERDICTS  # noqa: E402


def confusion_figure(matrix: np.ndarray, rows: Sequence[str], columns: Sequence[str] = VERDICTS, title: str = "",
                     *, ax=None, xlabel: str = "verdict", ylabel: str = "actual outcome"):
    """A confusion matrix as counts over a colour of each row's share: rows the actual
    outcome (or true class), ``columns`` the verdict (or predicted class). Draws into
    ``ax`` where given (a panel of a larger figure), else into a new figure sized to the
    labels; returns the figure. Every protocol's confusion matrices are drawn by this."""
    matrix = np.asarray(matrix)
    many = max(len(rows), len(columns)) > 8
    if ax is None:
        width = max(4.8, 0.32 * len(columns) + 3.0)
        height = 0.32 * len(rows) + 2.0 if many else 0.6 * len(rows) + 1.6
        fig, ax = plt.subplots(figsize=(width, height))
    else:
        fig = ax.figure
    share = matrix / np.maximum(matrix.sum(axis=1, keepdims=True), 1)
    ax.imshow(share, cmap="Blues", vmin=0, vmax=1, aspect="auto")
    size = 6 if many else 9
    for i in range(matrix.shape[0]):
        for j in range(matrix.shape[1]):
            if matrix[i, j] or not many:
                ax.text(j, i, str(matrix[i, j]), ha="center", va="center", fontsize=size + 1,
                        color="white" if share[i, j] > 0.5 else "black")
    long = many or max(len(str(c)) for c in columns) > 16
    ax.set_xticks(range(len(columns)), columns, rotation=90 if long and len(columns) > 2 else 0, fontsize=size)
    ax.set_yticks(range(len(rows)), rows, fontsize=size)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    if fig.axes == [ax]:
        fig.tight_layout()
    return fig


def heatmap_figure(grid: np.ndarray, rows: Sequence, columns: Sequence, row_label: str, column_label: str,
                   title: str = "", fmt: str = "{:.2f}", vmax: float | None = None):
    """A metric over a grid of two parameters (rows x columns), each cell written out."""
    grid = np.asarray(grid, float)
    fig, ax = plt.subplots(figsize=(5.5, 3.6))
    im = ax.imshow(grid, cmap="Reds", vmin=0 if vmax is not None else None, vmax=vmax, aspect="auto")
    for i in range(grid.shape[0]):
        for j in range(grid.shape[1]):
            ax.text(j, i, fmt.format(grid[i, j]), ha="center", va="center", fontsize=8)
    ax.set_xticks(range(len(columns)), [f"{c:g}" if isinstance(c, float) else str(c) for c in columns])
    ax.set_yticks(range(len(rows)), [f"{r:g}" if isinstance(r, float) else str(r) for r in rows])
    ax.set_xlabel(column_label)
    ax.set_ylabel(row_label)
    ax.set_title(title)
    fig.colorbar(im, ax=ax)
    fig.tight_layout()
    return fig


def labelled_heatmap(values: np.ndarray, rows: Sequence[str], extent: tuple[float, float] | None = None, *,
                     xlabel: str = "time (s)", colorbar_label: str = "", vmin: float | None = None,
                     vmax: float | None = None, cmap: str = "coolwarm", title: str = "", ax=None):
    """A matrix ``values`` (k, n) drawn as an image, one labelled row per ``rows`` entry
    (top to bottom), its columns spread evenly over ``extent`` = (start, end) on the x
    axis (e.g. seconds; None: column index), with a colour bar. Draws into ``ax`` where
    given, else into a new figure; returns the figure."""
    values = np.asarray(values, float)
    if values.ndim != 2 or values.shape[0] != len(rows):
        raise ValueError(f"labelled_heatmap: values must be (len(rows)={len(rows)}, n), got {values.shape}")
    if ax is None:
        fig, ax = plt.subplots(figsize=(7.0, 0.28 * len(rows) + 1.6))
    else:
        fig = ax.figure
    n = values.shape[1]
    x0, x1 = (-0.5, n - 0.5) if extent is None else (float(extent[0]), float(extent[1]))
    im = ax.imshow(values, cmap=cmap, vmin=vmin, vmax=vmax, aspect="auto", interpolation="nearest",
                   extent=(x0, x1, len(rows) - 0.5, -0.5))
    ax.set_yticks(range(len(rows)), list(rows), fontsize=8)
    ax.set_xlabel(xlabel)
    ax.set_title(title)
    fig.colorbar(im, ax=ax, label=colorbar_label)
    if len(fig.axes) == 2:
        fig.tight_layout()
    return fig


def histograms_figure(panels: dict, bins: int = 50, value_range: tuple[float, float] | None = None,
                      xlabel: str = "", ylabel: str = "count", title: str = "", ncols: int = 4):
    """Panels of overlaid histograms: ``panels`` maps a panel title to {series name:
    values}; every series is drawn with ``bins`` bins over ``value_range`` (None: each
    panel's data range), series in the same colours in every panel; returns the figure."""
    names = list(panels)
    if not names:
        raise ValueError("histograms_figure: no panels")
    ncols = max(1, min(ncols, len(names)))
    nrows = int(np.ceil(len(names) / ncols))
    fig, axes = plt.subplots(nrows, ncols, figsize=(3.2 * ncols, 2.4 * nrows + 0.6), squeeze=False)
    colours = ["tab:red", "tab:blue", "tab:green", "tab:orange", "tab:purple"]
    for i, name in enumerate(names):
        ax = axes[i // ncols][i % ncols]
        for j, (series, vals) in enumerate(panels[name].items()):
            vals = np.asarray(vals, float)
            vals = vals[np.isfinite(vals)]
            ax.hist(vals, bins=bins, range=value_range, color=colours[j % len(colours)], alpha=0.6, label=series)
        ax.set_title(str(name), fontsize=9)
        ax.set_xlabel(xlabel, fontsize=8)
        ax.set_ylabel(ylabel, fontsize=8)
        ax.tick_params(labelsize=7)
        if value_range is not None:
            ax.set_xlim(*value_range)
    for i in range(len(names), nrows * ncols):
        axes[i // ncols][i % ncols].axis("off")
    axes[0][0].legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def hose_figure(detector, examples: Sequence, k: float | None = None, title: str = ""):
    """Mean ± kσ of every TPEM channel over time, with example sequences drawn in.

    ``examples`` are FeatureSeq objects (e.g. one successful and one failed trial)."""
    k = detector.k if k is None else k
    if getattr(detector, "phases_", ("",)) == ("",):
        t = np.arange(0.0, detector.duration_ + detector.period_ / 2, detector.period_)
        mu, sig = detector.hose(t)
    else:  # a hose that follows the skill's phases: drawn along the first example's phases
        t = np.asarray(examples[0].t, float)
        mu, sig = detector.hose_along(examples[0])
        title = f"{title} (hose along the phases of {examples[0].label}, seed {examples[0].meta.get('seed')})"
    names = detector.channels_
    n = len(names)
    ncol = 3
    nrow = int(np.ceil(n / ncol))
    fig, axes = plt.subplots(nrow, ncol, figsize=(12, 2.0 * nrow), sharex=True, squeeze=False)
    n_scalar = mu.shape[1]
    colours = ["tab:green", "tab:red", "tab:purple", "tab:orange"]
    scores = [detector.score(e) for e in examples]
    for c, name in enumerate(names):
        ax = axes[c // ncol][c % ncol]
        if c < n_scalar:
            m, s = mu[:, c], sig[:, c]
            ax.fill_between(t, m - k * s, m + k * s, color="0.8", label=f"mean ± {k:g}σ")
            ax.plot(t, m, color="0.3", lw=0.8)
            for e, col in zip(examples, colours):
                ax.plot(e.t, e.values[:, detector.scalar_columns_[c]], color=col, lw=0.8,
                        label=f"{e.label} (seed {e.meta.get('seed')})")
        else:  # orientation error channels are plotted as z-scores
            ax.axhspan(-k, k, color="0.8")
            for e, sc, col in zip(examples, scores, colours):
                ax.plot(e.t, sc[:, c], color=col, lw=0.8)
            name = name + "  (|z|)"
        for e, col in zip(examples, colours):
            if e.onset is not None:
                ax.axvline(e.onset, color=col, ls="--", lw=0.7)
        ax.set_title(name, fontsize=9)
        ax.tick_params(labelsize=7)
    for c in range(n, nrow * ncol):
        axes[c // ncol][c % ncol].axis("off")
    axes[0][0].legend(fontsize=6, loc="best")
    for ax in axes[-1]:
        ax.set_xlabel("time in skill (s)", fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def lines_figure(panels: dict, title: str = "", ncols: int = 3, panel_size: tuple[float, float] = (4.0, 2.8)):
    """Panels of line plots: ``panels`` maps a panel title to {``series``: {name: (x, y)},
    ``xlabel``, ``ylabel`` (with units), optional ``step`` (draw as steps, e.g. classes
    over time), ``ylim``, ``yticks`` ((positions, labels))}; returns the figure. Training
    curves, ROC curves and signals over time are all drawn by this."""
    names = list(panels)
    if not names:
        raise ValueError("lines_figure: no panels")
    ncols = max(1, min(ncols, len(names)))
    nrows = int(np.ceil(len(names) / ncols))
    fig, axes = plt.subplots(nrows, ncols, figsize=(panel_size[0] * ncols, panel_size[1] * nrows + 0.6),
                             squeeze=False)
    for i, name in enumerate(names):
        ax, spec = axes[i // ncols][i % ncols], panels[name]
        for series, (x, y) in spec["series"].items():
            if spec.get("step"):
                ax.step(np.asarray(x), np.asarray(y), where="post", label=series, lw=1)
            else:
                ax.plot(np.asarray(x), np.asarray(y), label=series, lw=1)
        ax.set_title(str(name), fontsize=9)
        ax.set_xlabel(spec.get("xlabel", ""), fontsize=8)
        ax.set_ylabel(spec.get("ylabel", ""), fontsize=8)
        if spec.get("ylim") is not None:
            ax.set_ylim(*spec["ylim"])
        if spec.get("yticks") is not None:
            ax.set_yticks(*spec["yticks"], fontsize=6)
        ax.tick_params(labelsize=7)
        if len(spec["series"]) > 1:
            ax.legend(fontsize=6)
    for i in range(len(names), nrows * ncols):
        axes[i // ncols][i % ncols].axis("off")
    fig.suptitle(title)
    fig.tight_layout()
    return fig
