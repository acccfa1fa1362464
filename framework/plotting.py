"""Figures that are part of a result: the confusion matrix (of every protocol), TPEM's hose,
a labelled heat map of rows over time (e.g. CITR's task fingerprints) and panels of
overlaid histograms (e.g. CITR's per-class accuracies over rotations, the paper's Fig. 7)
and panels of line plots (training curves, ROC curves, signals over time: Softbot's
Fig. 6 to 8).

Readable in the MLflow UI: every text is at least ``MIN_FONT_PT`` points at the figure's
size (the defaults below, set on import for every figure of the process), axes carry
their units (``unit_of`` reads them from the framework's column and signal names),
legends group trials by kind ("successful test", "failed test, onset"), never by seed,
and titles say what was run (``run_title``)."""
from __future__ import annotations

import re
from typing import Mapping, Sequence

import matplotlib

matplotlib.use("Agg")  # files only; no display on the machines this runs on
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from framework.evaluation import VERDICTS  # noqa: E402

#: the smallest text of any figure, points
MIN_FONT_PT = 9
plt.rcParams.update({
    "font.size": 10, "axes.titlesize": 10, "axes.labelsize": 10, "xtick.labelsize": MIN_FONT_PT,
    "ytick.labelsize": MIN_FONT_PT, "legend.fontsize": MIN_FONT_PT, "legend.title_fontsize": MIN_FONT_PT,
    "figure.titlesize": 11, "figure.dpi": 100, "savefig.dpi": 100,
})

# unit of a column or signal name (the framework's conventions, docs/architecture.md: SI)
_COLUMN_UNITS = (
    (r"[xyz]|pos_[xyz]", "m"),                      # position in the skill frame (skill_frame)
    (r"f[xyz]|\|f\||force(_\w+)?", "N"),            # force (skill_frame, kitting_multimodal, door)
    (r"[mt][xyz]|\|[mt]\||tau\d*|tau_ext\d*", "N·m"),  # moment, torque
    (r"v[xyz]|\|v\|", "m/s"),
    (r"w[xyz]|\|w\|", "rad/s"),
    (r"q\d+|r[xyz]|angle|\w+_err_[xyz]", "rad"),     # joint angles, rotations, orientation errors
    (r"dq\d+", "rad/s"),
    (r"tactile\w*(\.\w+)?", "Pa"),
    (r"speed", "m/s"),
)
# unit of component i of a named trial signal (``name[i]``), None: per component below
_SIGNAL_UNITS = {"q": "rad", "dq": "rad/s", "tau": "N·m", "tau_ext": "N·m", "tactile": "Pa"}
_SIGNAL_SPLIT = {"wrench": ("N", "N·m"), "ft": ("N", "N·m"), "pose": ("m", "1"), "twist": ("m/s", "rad/s"),
                 "push": ("N", "N·m")}


def unit_of(name: str) -> str | None:
    """The unit of a feature column or signal component ``name`` by the framework's
    naming conventions (``fx`` N, ``mx`` N·m, ``x`` m, ``wrench_B[4]`` N·m, ``q[2]`` rad,
    ``tactile_left.std`` Pa, ``q_err_x`` rad, ...); None where the name does not say."""
    name = str(name)
    m = re.fullmatch(r"(\w+?)(?:_[A-Z]\w*)?\[(\d+)\]", name)
    if m:
        base, i = m.group(1), int(m.group(2))
        for key, unit in _SIGNAL_UNITS.items():
            if base == key or (key == "tactile" and base.startswith("tactile")):
                return unit
        for key, (first, rest) in _SIGNAL_SPLIT.items():
            if base.startswith(key):
                return first if i < 3 else rest
        return None
    for pattern, unit in _COLUMN_UNITS:
        if re.fullmatch(pattern, name):
            return unit
    return None


def with_unit(name: str, unit: str | None = None) -> str:
    """An axis label: ``name (unit)``, the unit from ``unit_of`` where not given; the
    name alone where no unit is known."""
    unit = unit_of(name) if unit is None else unit
    return f"{name} ({unit})" if unit else str(name)


def nonnegative(name: str) -> bool:
    """Whether the quantity named ``name`` cannot be negative (a norm, a pressure, a
    spread): its band is clipped at 0."""
    name = str(name)
    return name.startswith("|") or name.startswith("tactile") or name.endswith((".std", ".max", ".top5", ".mean"))


def params_text(params: Mapping, keys: Sequence[str] | None = None, width: int = 60) -> str:
    """``k=4, l=20``: the ``keys`` of ``params`` (default every number, bool or short
    string), cut at about ``width`` characters."""
    out = []
    for key in (keys if keys is not None else params):
        if key not in params:
            continue
        v = params[key]
        if keys is None and not (isinstance(v, (int, float, bool)) or (isinstance(v, str) and len(v) <= 12)):
            continue
        out.append(f"{key}={v:g}" if isinstance(v, float) else f"{key}={v}")
    text = ", ".join(out)
    return text if len(text) <= width else text[:width - 1].rsplit(", ", 1)[0] + ", …"


def counts_text(counts: Mapping[str, int]) -> str:
    """``20 (10 success, 10 obstructed)`` of {outcome: count}."""
    counts = {o: int(n) for o, n in counts.items() if n}
    inner = ", ".join(f"{n} {o}" for o, n in counts.items())
    return f"{sum(counts.values())} ({inner})" if len(counts) > 1 else (inner or "0")


def run_title(what: str, names: Mapping[str, str] | None = None, params: str = "",
              train: Mapping[str, int] | None = None, test: Mapping[str, int] | None = None) -> str:
    """A figure title that says what was run: ``what`` (e.g. "tpem hose") with its
    ``params`` (e.g. "k=4, l=20"), then the task (or source), robot and backend of
    ``names`` (those given; a recorded ``dataset`` by its name), then the trial counts of
    ``train`` and ``test`` ({outcome: count}) on a second line."""
    names = {k: v for k, v in dict(names or {}).items() if v and v != "-"}
    head = what + (f" ({params})" if params else "")
    if names.get("dataset"):
        head += f", dataset {names['dataset']}"
    else:
        task = names.get("task") or names.get("source")
        if task:
            head += f", {task} task"
        if names.get("robot"):
            head += f", {names['robot']}" + (f" on {names['backend']}" if names.get("backend") else "")
    parts = [f"{label} {counts_text(c)}" for label, c in (("train", train), ("test", test)) if c]
    return head + ("\ntrials: " + "; ".join(parts) if parts else "")


#: what the cells of ``confusion_figure`` show, for a caller that titles a grid of them
CONFUSION_NOTE = "cells: trial count (share of its row); colour: share, rows normalised"


def confusion_note(counted: str = "trial") -> str:
    """``CONFUSION_NOTE`` for cells that count ``counted`` (trial, sample, ...)."""
    return CONFUSION_NOTE.replace("trial", counted, 1)


def wrap(text: str, width_in: float, pt: float = 10) -> str:
    """``text`` with each line wrapped to fit ``width_in`` inches at ``pt`` points
    (about 0.6 pt of width per character)."""
    import textwrap

    chars = max(20, int(width_in * 72 / (0.6 * pt)))
    return "\n".join(textwrap.fill(line, chars, break_on_hyphens=False) for line in str(text).split("\n"))


def confusion_figure(matrix: np.ndarray, rows: Sequence[str], columns: Sequence[str] = VERDICTS, title: str = "",
                     *, ax=None, xlabel: str = "verdict", ylabel: str = "actual outcome", note: bool = True,
                     counted: str = "trial"):
    """A confusion matrix: each cell its count and its share of the row, the colour the
    share (rows normalised: each row sums to 1 over its outcome's trials), the row's
    count beside its label (of ``counted``: trials, or samples of a per-sample
    classifier). Rows the actual outcome (or true class), ``columns`` the verdict (or
    predicted class). ``note`` says this under the x label (``confusion_note``; a grid of
    panels says it once in its title instead). Draws into
    ``ax`` where given (a panel of a larger figure), else into a new figure sized to
    the labels; returns the figure. Every protocol's confusion matrices are drawn by this."""
    matrix = np.asarray(matrix)
    many = max(len(rows), len(columns)) > 8
    if ax is None:
        width = max(6.5, 0.42 * len(columns) + 4.0)
        title = wrap(title, width - 0.3)
        height = (0.36 * len(rows) + 2.6 if many else 0.8 * len(rows) + 2.2) + 0.2 * title.count("\n")
        fig, ax = plt.subplots(figsize=(width, height))
    else:
        fig = ax.figure
    totals = matrix.sum(axis=1)
    share = matrix / np.maximum(totals[:, None], 1)
    ax.imshow(share, cmap="Blues", vmin=0, vmax=1, aspect="auto")
    for i in range(matrix.shape[0]):
        for j in range(matrix.shape[1]):
            if matrix[i, j] or not many:
                text = str(matrix[i, j]) if many else f"{matrix[i, j]}\n({100 * share[i, j]:.0f} %)"
                ax.text(j, i, text, ha="center", va="center", fontsize=MIN_FONT_PT if many else 10,
                        color="white" if share[i, j] > 0.5 else "black")
    long = many or max(len(str(c)) for c in columns) > 16
    ax.set_xticks(range(len(columns)), columns, rotation=90 if long and len(columns) > 2 else 0)
    ax.set_yticks(range(len(rows)), [f"{r} (n={n})" for r, n in zip(rows, totals)])
    ax.set_xlabel(xlabel + (f"\n{confusion_note(counted)}" if note else ""))
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    if fig.axes == [ax]:
        fig.tight_layout()
    return fig


def heatmap_figure(grid: np.ndarray, rows: Sequence, columns: Sequence, row_label: str, column_label: str,
                   title: str = "", fmt: str = "{:.2f}", vmax: float | None = None, colorbar_label: str = ""):
    """A metric over a grid of two parameters (rows x columns), each cell written out;
    ``colorbar_label`` names the metric and its unit."""
    grid = np.asarray(grid, float)
    fig, ax = plt.subplots(figsize=(max(6.0, 0.7 * len(columns) + 3.0), max(4.0, 0.45 * len(rows) + 2.2)))
    im = ax.imshow(grid, cmap="Reds", vmin=0 if vmax is not None else None, vmax=vmax, aspect="auto")
    for i in range(grid.shape[0]):
        for j in range(grid.shape[1]):
            ax.text(j, i, fmt.format(grid[i, j]), ha="center", va="center", fontsize=MIN_FONT_PT)
    ax.set_xticks(range(len(columns)), [f"{c:g}" if isinstance(c, float) else str(c) for c in columns])
    ax.set_yticks(range(len(rows)), [f"{r:g}" if isinstance(r, float) else str(r) for r in rows])
    ax.set_xlabel(column_label)
    ax.set_ylabel(row_label)
    ax.set_title(wrap(title, fig.get_size_inches()[0] - 1.5))
    fig.colorbar(im, ax=ax, label=colorbar_label)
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
        fig, ax = plt.subplots(figsize=(8.0, 0.32 * len(rows) + 2.0))
    else:
        fig = ax.figure
    n = values.shape[1]
    x0, x1 = (-0.5, n - 0.5) if extent is None else (float(extent[0]), float(extent[1]))
    im = ax.imshow(values, cmap=cmap, vmin=vmin, vmax=vmax, aspect="auto", interpolation="nearest",
                   extent=(x0, x1, len(rows) - 0.5, -0.5))
    ax.set_yticks(range(len(rows)), list(rows))
    ax.set_xlabel(xlabel)
    ax.set_title(wrap(title, fig.get_size_inches()[0] - 1.5))
    fig.colorbar(im, ax=ax, label=colorbar_label)
    if len(fig.axes) == 2:
        fig.tight_layout()
    return fig


def histograms_figure(panels: dict, bins: int = 50, value_range: tuple[float, float] | None = None,
                      xlabel: str = "", ylabel: str = "count", title: str = "", ncols: int = 4):
    """Panels of overlaid histograms: ``panels`` maps a panel title to {series name:
    values}; every series is drawn with ``bins`` bins over ``value_range`` (None: each
    panel's data range), series in the same colours in every panel, one legend for the
    figure; returns the figure."""
    names = list(panels)
    if not names:
        raise ValueError("histograms_figure: no panels")
    ncols = max(1, min(ncols, len(names)))
    nrows = int(np.ceil(len(names) / ncols))
    fig, axes = plt.subplots(nrows, ncols, figsize=(3.6 * ncols, 2.8 * nrows + 1.2), squeeze=False)
    colours = ["tab:red", "tab:blue", "tab:green", "tab:orange", "tab:purple"]
    for i, name in enumerate(names):
        ax = axes[i // ncols][i % ncols]
        for j, (series, vals) in enumerate(panels[name].items()):
            vals = np.asarray(vals, float)
            vals = vals[np.isfinite(vals)]
            ax.hist(vals, bins=bins, range=value_range, color=colours[j % len(colours)], alpha=0.6, label=series)
        ax.set_title(str(name))
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        if value_range is not None:
            ax.set_xlim(*value_range)
    for i in range(len(names), nrows * ncols):
        axes[i // ncols][i % ncols].axis("off")
    return _finish(fig, axes, title)


def _finish(fig, axes, title: str, legend: bool = True, ncol: int = 4):
    """The figure's title, one legend for all panels below it, and a layout that keeps
    both clear of the panels."""
    title = wrap(title, fig.get_size_inches()[0] - 0.3, 11)
    n_title = title.count("\n") + 1 if title else 0
    handles, labels = [], []
    if legend:
        for ax in np.ravel(axes):
            for h, lab in zip(*ax.get_legend_handles_labels()):
                if lab not in labels and not lab.startswith("_"):
                    handles.append(h)
                    labels.append(lab)
    rows = int(np.ceil(len(labels) / ncol)) if labels else 0
    height = fig.get_size_inches()[1]
    top_in = 0.1 + 0.22 * n_title + 0.24 * rows  # inches above the panels
    fig.tight_layout(rect=(0, 0, 1, 1 - top_in / height))  # before the title: tight_layout would make room again
    if title:
        fig.suptitle(title, y=1 - 0.04 / height, va="top")
    if labels:
        fig.legend(handles, labels, loc="upper center", ncol=min(ncol, len(labels)), frameon=False,
                   bbox_to_anchor=(0.5, 1 - (0.06 + 0.22 * n_title) / height))
    return fig


def hose_figure(detector, examples: Sequence, k: float | None = None, title: str = "", n_train: int | None = None):
    """TPEM's hose: the training mean ± kσ of every channel over time, with example
    sequences (FeatureSeq, e.g. one successful and one failed test trial) drawn in, the
    failed ones' anomaly onset and every example's first alarm marked.

    Scalar channels are drawn in their units (``unit_of``: m, N, N·m, ...), the band
    clipped at 0 for a quantity that cannot be negative (``nonnegative``). Orientation
    channels (``q_err_x`` ...: the rotation error about the mean orientation, rad, about
    the skill frame's x, y, z) are drawn as TPEM scores them, |z| = |error| / σ
    (dimensionless), whose band 0..k (no alarm below k) starts at 0 since |z| >= 0.
    ``n_train`` (training trials) goes into the band's legend entry."""
    from framework.trial import is_success

    k = detector.k if k is None else k
    phased = getattr(detector, "phases_", ("",)) != ("",)
    if not phased:
        t = np.arange(0.0, detector.duration_ + detector.period_ / 2, detector.period_)
        mu, sig = detector.hose(t)
    else:  # a hose that follows the skill's phases: drawn along the first example's phases
        t = np.asarray(examples[0].t, float)
        mu, sig = detector.hose_along(examples[0])
    names = detector.channels_
    n = len(names)
    ncol = 3
    nrow = int(np.ceil(n / ncol))
    fig, axes = plt.subplots(nrow, ncol, figsize=(13, 2.5 * nrow + 1.6), sharex=True, squeeze=False)
    n_scalar = mu.shape[1]
    colours = {"successful": ["tab:green", "tab:olive"], "failed": ["tab:red", "tab:purple", "tab:orange"]}
    kinds = ["successful" if is_success(e.label) else "failed" for e in examples]
    count = {kind: kinds.count(kind) for kind in set(kinds)}
    style = []
    for i, (e, kind) in enumerate(zip(examples, kinds)):
        nth = kinds[:i].count(kind)
        label = f"{kind} test" + (f" ({e.label})" if kind == "failed" else "")
        if count[kind] > 1:
            label = f"{kind} test (n={count[kind]})"
        style.append((colours[kind][nth % len(colours[kind])], label if nth == 0 else "_", kind, nth == 0))
    scores = [detector.score(e) for e in examples]
    alarms = [np.asarray(detector.alarm(e), bool) for e in examples]
    band = f"training mean ± {k:g}σ" + (f" (n={n_train})" if n_train else "")
    clipped = False
    for c, name in enumerate(names):
        ax = axes[c // ncol][c % ncol]
        if c < n_scalar:
            m, s = mu[:, c], sig[:, c]
            lo = m - k * s
            if nonnegative(name):
                clipped |= bool((lo < 0).any())
                lo = np.maximum(lo, 0.0)
            ax.fill_between(t, lo, m + k * s, color="0.82", label=band)
            ax.plot(t, m, color="0.35", lw=0.9, label="training mean")
            for e, (col, label, _, _) in zip(examples, style):
                ax.plot(e.t, e.values[:, detector.scalar_columns_[c]], color=col, lw=1.0, label=label)
            ax.set_title(name)
            ax.set_ylabel(with_unit(name))
        else:  # orientation error channels, as TPEM scores them: |z|
            ax.axhspan(0.0, k, color="0.82", label=f"|z| ≤ k = {k:g}: no alarm (band from 0, as |z| ≥ 0)")
            ax.axhline(k, color="0.35", lw=0.9, ls=":")
            for e, sc, (col, label, _, _) in zip(examples, scores, style):
                ax.plot(e.t, sc[:, c], color=col, lw=1.0, label=label)
            ax.set_ylim(bottom=0.0)
            ax.set_title(f"{name}: orientation error about {name[-1]}")
            ax.set_ylabel("|z| = |error| / σ (1)")
        for e, a, (col, _, kind, first) in zip(examples, alarms, style):
            if e.onset is not None:
                ax.axvline(e.onset, color=col, ls="--", lw=1.0, label=f"{kind} test, onset" if first else "_")
            if a.any():
                ax.axvline(float(np.asarray(e.t)[np.argmax(a)]), color=col, ls=":", lw=1.2,
                           label=f"{kind} test, first alarm" if first else "_")
    for c in range(n, nrow * ncol):
        axes[c // ncol][c % ncol].axis("off")
    for c in range(n):
        if c + ncol >= n:  # the lowest panel of its column
            axes[c // ncol][c % ncol].set_xlabel("time in skill (s)")
            axes[c // ncol][c % ncol].xaxis.set_tick_params(labelbottom=True)
    notes = []
    if phased:
        first = examples[0]
        notes.append(f"hose along the phases of the {kinds[0]} test trial ({first.label})")
    if clipped:
        notes.append("band clipped at 0 where the quantity cannot be negative")
    if n > n_scalar:
        notes.append("q_err_*: |z| = |orientation error| / σ, the score TPEM compares with k")
    full = title + ("\n" + "; ".join(notes) if notes else "")
    return _finish(fig, axes, full, ncol=4)


def lines_figure(panels: dict, title: str = "", ncols: int = 3, panel_size: tuple[float, float] = (4.4, 3.0),
                 legend: str = "panel"):
    """Panels of line plots: ``panels`` maps a panel title to {``series``: {name: (x, y)},
    ``xlabel``, ``ylabel`` (with units), optional ``step`` (draw as steps, e.g. classes
    over time), ``ylim``, ``yticks`` ((positions, labels))}; ``legend`` ``panel`` (one per
    panel of more than one series) or ``figure`` (one for all, below the title: the same
    series in every panel); returns the figure. Training curves, ROC curves and signals
    over time are all drawn by this."""
    names = list(panels)
    if not names:
        raise ValueError("lines_figure: no panels")
    ncols = max(1, min(ncols, len(names)))
    nrows = int(np.ceil(len(names) / ncols))
    fig, axes = plt.subplots(nrows, ncols, figsize=(panel_size[0] * ncols, panel_size[1] * nrows + 1.0),
                             squeeze=False)
    for i, name in enumerate(names):
        ax, spec = axes[i // ncols][i % ncols], panels[name]
        for series, (x, y) in spec["series"].items():
            if spec.get("step"):
                ax.step(np.asarray(x), np.asarray(y), where="post", label=series, lw=1)
            else:
                ax.plot(np.asarray(x), np.asarray(y), label=series, lw=1)
        ax.set_title(str(name))
        ax.set_xlabel(spec.get("xlabel", ""))
        ax.set_ylabel(spec.get("ylabel", ""))
        if spec.get("ylim") is not None:
            ax.set_ylim(*spec["ylim"])
        if spec.get("yticks") is not None:
            ax.set_yticks(*spec["yticks"])
        if legend == "panel" and len(spec["series"]) > 1:
            ax.legend(loc="best")
    for i in range(len(names), nrows * ncols):
        axes[i // ncols][i % ncols].axis("off")
    return _finish(fig, axes, title, legend=legend == "figure")
