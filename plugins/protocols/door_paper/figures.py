"""Figures and tables of the door haptics paper: recognition error against the PCA
dimension (Fig. 7), the PCA scatter (Fig. 6), the excess-force curves (Fig. 11), the
tangential force against the opening angle per mechanism with mean +- sigma (Figs. 1, 4,
5) and the maximum force to open each class by 10 degrees (Fig. 10). Confusion matrices
are drawn by framework.plotting.confusion_figure, as for every protocol.
"""
from __future__ import annotations

from collections import defaultdict

import numpy as np

from framework.plotting import plt  # matplotlib.pyplot on the file-only Agg backend


def log(tracker, fig, name: str) -> None:
    """Log ``fig`` as artifact ``name`` and close it."""
    tracker.log_figure(fig, name)
    plt.close(fig)


def matrix_csv(M, labels) -> str:
    """A confusion matrix as CSV: rows true, columns predicted."""
    head = "true\\predicted," + ",".join(labels)
    return "\n".join([head] + [f"{l}," + ",".join(map(str, row)) for l, row in zip(labels, M)]) + "\n"


def loo_errors(rows, dims, classifiers):
    """Fig. 7: cross-validation error against the PCA dimension, per classifier."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.4), sharey=True)
    for ax, proto, title in ((axes[0], "loo_accuracy_mechanism", "specific mechanism (leave one out)"),
                             (axes[1], "loo_accuracy_class_unseen", "class of an unseen mechanism")):
        for c in classifiers:
            acc = [a for p, cc, _, a in rows if p == proto and cc == c]
            ax.plot(dims, 1 - np.array(acc), marker="o", label=c)
        ax.set_xlabel("PCA dimension")
        ax.set_title(title)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("cross-validation error (share of openings)")
    axes[0].legend()
    fig.tight_layout()
    return fig


def pca_scatter(Z, cls, ratio):
    """Fig. 6: the haptic vectors on the first two principal components, by class."""
    fig, ax = plt.subplots(figsize=(6, 5))
    for c in sorted(set(cls)):
        m = cls == c
        ax.scatter(Z[m, 0], Z[m, 1], s=12, label=c, alpha=0.7)
    ax.set_xlabel(f"PC 1 (N; {100 * ratio[0]:.0f} % of the variance)")
    ax.set_ylabel(f"PC 2 (N; {100 * ratio[1]:.0f} % of the variance)")
    ax.legend()
    ax.set_title(f"haptic interaction vectors (tangential force per angle bin),\n"
                 f"first two principal components, {len(cls)} openings")
    fig.tight_layout()
    return fig


def excess_curves(curves, op: int, detectors):
    """Fig. 11: mean excess force (N) against the false-alarm rate, per detector."""
    fig, ax = plt.subplots(figsize=(6, 4.5))
    for det in detectors:
        if (det, op) in curves:
            _, fp, ex = curves[(det, op)]
            order = np.argsort(fp)
            ax.plot(100 * fp[order], ex[order], marker=".", label=det)
    ax.set_xlabel("false-alarm rate: angles where the threshold lies below the force (%)")
    ax.set_ylabel("mean excess force (N)")
    ax.set_title(f"rigid collision, {'first' if op == 1 else 'second'} operation")
    ax.set_xlim(0, 30)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    return fig


def forces(vecs):
    """Figs. 1, 4, 5: tangential force (N) against the opening angle, per class and mechanism."""
    classes = sorted({v.meta.get("mechanism_class") for v in vecs})
    bin_deg = vecs[0].meta.get("bin_deg", 1.0)
    fig, axes = plt.subplots(1, len(classes), figsize=(4.2 * len(classes), 3.8), squeeze=False)
    for ax, c in zip(axes[0], classes):
        by_mech = defaultdict(list)
        for v in vecs:
            if v.meta.get("mechanism_class") == c:
                by_mech[v.meta.get("mechanism")].append(v.values)
        for mech, rows in sorted(by_mech.items()):
            F = np.array(rows)
            deg = np.arange(F.shape[1]) * bin_deg
            with np.errstate(invalid="ignore"):
                mu, sd = np.nanmean(F, 0), np.nanstd(F, 0)
            line, = ax.plot(deg, mu, lw=1, label=f"{mech[:24]} (n={len(rows)})")
            ax.fill_between(deg, mu - sd, mu + sd, color=line.get_color(), alpha=0.15)
        ax.set_title(c)
        ax.set_xlabel("opening angle (deg)")
        ax.grid(alpha=0.3)
        if len(by_mech) <= 8:
            ax.legend()
        else:
            ax.text(0.98, 0.95, f"{len(by_mech)} mechanisms", transform=ax.transAxes, ha="right", va="top")
    axes[0][0].set_ylabel("tangential force (N), mean ± σ")
    fig.suptitle(f"tangential force against the opening angle (Figs. 1, 4, 5): {len(vecs)} openings, "
                 "mean ± σ per mechanism (n: its openings)")
    fig.tight_layout()
    return fig


def max_force_10deg(vecs):
    """Fig. 10: the largest tangential force (N) over the first 10 degrees, per class."""
    classes = sorted({v.meta.get("mechanism_class") for v in vecs})
    bin_deg = vecs[0].meta.get("bin_deg", 1.0)
    data = []
    for c in classes:
        F = np.array([v.values for v in vecs if v.meta.get("mechanism_class") == c])
        first = F[:, np.arange(F.shape[1]) * bin_deg < 10]
        data.append(np.nanmax(first, axis=1))
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.boxplot(data)
    ax.set_xticks(range(1, len(classes) + 1), classes)
    ax.set_ylabel("maximum tangential force over 0-10 deg (N)")
    ax.set_title(f"force to open by 10 degrees, {sum(len(d) for d in data)} openings")
    fig.tight_layout()
    return fig
