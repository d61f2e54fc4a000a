"""Figures (matplotlib, non-interactive Agg backend): recordings, belief ribbons, confusions.

Nothing below `terrainest` imports this module.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Sequence

import numpy as np

__all__ = ["plot_recording", "plot_confusion", "plot_belief", "terrain_colours"]


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt



def _save(plt: Any, fig: Any, path: "str | os.PathLike", *, rect: Any = None) -> Path:
    """Lay `fig` out (within `rect` of the figure, if given), write it to `path` (PNG, 110 dpi),
    close it and return the path."""
    fig.tight_layout(**({} if rect is None else {"rect": rect}))
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path

def terrain_colours(names: Sequence[str]) -> dict[str, Any]:
    """A stable colour per terrain name ("new" is always black)."""
    plt = _pyplot()
    cmap = plt.get_cmap("tab20")
    out = {}
    for k, name in enumerate(sorted(set(names) - {"new"})):
        out[name] = cmap(k % 20)
    out["new"] = (0.0, 0.0, 0.0, 1.0)
    return out


def _label_spans(labels: np.ndarray) -> list[tuple[int, int, str]]:
    spans, start = [], 0
    for k in range(1, labels.size + 1):
        if k == labels.size or labels[k] != labels[start]:
            spans.append((start, k, str(labels[start])))
            start = k
    return spans


def plot_recording(rec: Any, path: "str | os.PathLike", *, title: str | None = None,
                   max_seconds: float | None = None) -> Path:
    """Plot every channel of a recording over time, terrain segments shaded; write a PNG."""
    plt = _pyplot()
    t, sig, labels = rec.t, rec.signals, rec.labels
    if max_seconds is not None:
        keep = t < t[0] + max_seconds
        t, sig, labels = t[keep], sig[keep], labels[keep]
    fig, axes = plt.subplots(rec.n_channels, 1, sharex=True, figsize=(10, 1.6 + 1.4 * rec.n_channels),
                             squeeze=False)
    colours = terrain_colours([s for s in set(labels.tolist()) if s])
    for k, ax in enumerate(axes[:, 0]):
        ax.plot(t, sig[:, k], lw=0.7, color="k")
        ax.set_ylabel(rec.channels[k], fontsize=8)
        for a, b, name in _label_spans(labels):
            if name:
                ax.axvspan(t[a], t[b - 1], color=colours[name], alpha=0.15, lw=0)
        lost = np.isnan(sig[:, k])
        if lost.any():
            for a, b, flag in _label_spans(lost.astype(str)):
                if flag == "True":
                    ax.axvspan(t[a], t[b - 1], color="red", alpha=0.25, lw=0)
    axes[-1, 0].set_xlabel("time [s]")
    handles = [plt.Rectangle((0, 0), 1, 1, color=colours[n], alpha=0.4) for n in colours if n != "new"]
    if handles:
        fig.legend(handles, [n for n in colours if n != "new"], loc="upper right", fontsize=8,
                   ncol=min(6, len(handles)))
    fig.suptitle(title or f"{rec.meta.get('rig', 'recording')}: {', '.join(rec.channels)}", fontsize=10)
    return _save(plt, fig, path, rect=(0, 0, 1, 0.94))


def plot_confusion(matrix: Any, rows: Sequence[str], cols: Sequence[str], path: "str | os.PathLike",
                   *, title: str = "", percent: bool = True) -> Path:
    """A confusion matrix as a table of percentages (rows: actual, columns: predicted)."""
    plt = _pyplot()
    m = np.asarray(matrix, dtype=float)
    fig, ax = plt.subplots(figsize=(1.0 + 0.8 * len(cols), 0.8 + 0.55 * len(rows)))
    ax.imshow(m, cmap="Blues", vmin=0, vmax=100 if percent else max(1.0, m.max()))
    for i in range(m.shape[0]):
        for j in range(m.shape[1]):
            ax.text(j, i, f"{m[i, j]:.0f}" if percent else f"{m[i, j]:.2g}", ha="center", va="center",
                    fontsize=8, color="white" if m[i, j] > (60 if percent else 0.6 * m.max()) else "black")
    ax.set_xticks(range(len(cols)), cols, rotation=45, ha="right", fontsize=8)
    ax.set_yticks(range(len(rows)), rows, fontsize=8)
    ax.set_xlabel("predicted")
    ax.set_ylabel("actual")
    ax.set_title(title, fontsize=9)
    return _save(plt, fig, path)


def plot_belief(t: Any, probs: Any, hypotheses: Sequence[str], path: "str | os.PathLike", *,
                truth: Sequence[str] | None = None, faults: Sequence[dict] | None = None,
                title: str = "") -> Path:
    """The belief over time as a ribbon of stacked hypothesis probabilities.

    Parameters
    ----------
    t : array, shape (n,)
        Window times in s.
    probs : array, shape (n, n_hypotheses)
    hypotheses : sequence of str
    truth : sequence of str, shape (n,), optional
        True terrain per window, drawn as a strip above the ribbon.
    faults : list of dict, optional
        ``{"kind": "dropout"|"bump", "start": s, "stop": s}``; dropouts shaded, bumps marked.
    """
    plt = _pyplot()
    t = np.asarray(t, dtype=float)
    p = np.asarray(probs, dtype=float)
    names = list(hypotheses)
    colours = terrain_colours(names + (list(truth) if truth is not None else []))
    fig, ax = plt.subplots(figsize=(11, 3.6))
    ax.stackplot(t, p.T, colors=[colours[n] for n in names], labels=names, lw=0)
    ax.set_ylim(0, 1.12)
    ax.set_xlim(t[0], t[-1])
    if truth is not None:
        truth = np.asarray(truth)
        for a, b, name in _label_spans(truth):
            ax.axvspan(t[a], t[min(b, t.size - 1)], ymin=1.0 / 1.12 + 0.01, ymax=1.0,
                       color=colours.get(name, "grey"), lw=0)
    bumps = []
    for f in faults or []:
        if f.get("kind") == "dropout":
            ax.axvspan(f["start"], f["stop"], color="white", alpha=0.45, hatch="//", lw=0)
        elif f.get("kind") == "bump":
            bumps.append(f["start"])
    if bumps:
        ax.scatter(bumps, np.full(len(bumps), 1.0 + 0.06 / 1.12 * 1.12 * 0.5), marker="v", s=14,
                   color="red", zorder=5, clip_on=False, label="bump")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("P(terrain)")
    ax.set_title(title or "belief over time (top strip: true terrain; hatched: sensor loss; red marks: bumps)",
                 fontsize=9)
    ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=8)
    return _save(plt, fig, path)


def plot_detection_rates(table: dict, path: "str | os.PathLike", *, title: str = "") -> Path:
    """Seed B Table I / Fig. 4: new-terrain detection rate against M_disc per held-out terrain.

    `table` is the output of `terrainest.evaluation.seed_b.detection_rates`.
    """
    plt = _pyplot()
    grid = table["m_disc"]
    fig, ax = plt.subplots(figsize=(6, 3.6))
    for name, res in table["held_out"].items():
        ax.plot(grid, 100 * np.asarray(res["new_detected"]), marker="o", label=f"{name} (new)")
        ax.plot(grid, 100 * np.asarray(res["known_accepted"]), ls="--", color=ax.lines[-1].get_color(),
                alpha=0.6)
    ax.set_xlabel("M_disc")
    ax.set_ylabel("rate [%]")
    ax.set_ylim(0, 105)
    ax.set_title(title or "new terrain detected (solid) / known accepted (dashed)", fontsize=9)
    ax.legend(fontsize=7)
    return _save(plt, fig, path)


def plot_property_weights(estimates: dict, path: "str | os.PathLike", *, title: str = "") -> Path:
    """Seed B Fig. 10: each held-out terrain as weights of its two nearest known terrains.

    `estimates` is the output of `terrainest.evaluation.seed_b.property_estimates`.
    """
    plt = _pyplot()
    names = list(estimates)
    fig, axes = plt.subplots(1, len(names), figsize=(3.2 * len(names), 3.2), squeeze=False)
    for ax, name in zip(axes[0], names):
        w = estimates[name]["weights"]
        keys = [k for k in w if isinstance(w[k], (int, float))]
        ax.bar(keys, [w[k] for k in keys], color="tab:blue")
        ax.set_ylim(0, 1)
        ax.set_title(f"{name} =", fontsize=9)
        ax.tick_params(axis="x", labelsize=8, rotation=30)
    axes[0, 0].set_ylabel("weight x_nearest")
    fig.suptitle(title or "property estimate of an unknown terrain (two nearest known terrains)", fontsize=9)
    return _save(plt, fig, path)
