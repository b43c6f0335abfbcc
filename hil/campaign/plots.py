"""The figures of a campaign (matplotlib, headless Agg backend, PNG):

- ``heatmap.png``: the share of runs that pass in each cell of two parameters (e.g.
  ``amplitude_a`` × ``mu``), one panel for the ESP off and one for on when the campaign has
  both; each cell says ``passed/runs`` (runs with an error count as not passed);
- ``esp.png``: passed, failed, no verdict and errors with the ESP off against on;
- ``metrics.png``: the distribution of each metric (``m.<name>`` columns), ESP off and on
  overlaid.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

Row = dict[str, object]
HEATMAP = "heatmap.png"
ESP_BARS = "esp.png"
METRICS = "metrics.png"
MAX_METRICS = 12
"""At most this many metric panels (the ones with the most values)."""
OUTCOMES = ("pass", "fail", "no verdict", "error")


def outcome(row: Row) -> str:
    """``pass``, ``fail``, ``no verdict`` or ``error`` of a results row."""
    if row.get("error"):
        return "error"
    verdict = row.get("verdict")
    return verdict if isinstance(verdict, str) and verdict in ("pass", "fail") else "no verdict"


def _groups(rows: Sequence[Row]) -> list[tuple[str, list[Row]]]:
    """The rows by ESP off / on (one group ``all`` when the campaign does not vary it)."""
    states = sorted({r.get("esp") for r in rows if isinstance(r.get("esp"), bool)}, key=bool)
    if len(states) < 2:
        return [("all runs", list(rows))]
    return [(f"ESP {'on' if s else 'off'}", [r for r in rows if r.get("esp") is s]) for s in states]


def _sorted_values(values: set[object]) -> list[object]:
    return sorted(
        values, key=lambda v: (isinstance(v, str), v if not isinstance(v, str) else 0, str(v))
    )


def _finite(value: object) -> bool:
    """A number to plot (not true/false, text or infinite)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _label(value: object) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


def plot_campaign(rows: Sequence[Row], out: Path, x: str | None, y: str | None) -> list[Path]:
    """The figures of ``rows`` in folder ``out``: the heatmap when ``x`` and ``y`` are given,
    the ESP bars, the metric distributions when any run has metrics. The paths written."""
    if not rows:
        return []
    import matplotlib

    matplotlib.use("Agg")
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    if x is not None and y is not None:
        paths.append(plot_heatmap(rows, x, y, out / HEATMAP))
    paths.append(plot_esp(rows, out / ESP_BARS))
    metric_path = plot_metrics(rows, out / METRICS)
    if metric_path is not None:
        paths.append(metric_path)
    return paths


def plot_heatmap(rows: Sequence[Row], x: str, y: str, path: Path) -> Path:
    """Pass share over ``x`` (columns) × ``y`` (rows), a panel per ESP state."""
    import matplotlib.pyplot as plt

    xs = _sorted_values({r.get(x) for r in rows})
    ys = _sorted_values({r.get(y) for r in rows})
    groups = _groups(rows)
    width = max(4.0, 0.9 * len(xs) + 2.0)
    fig, axes = plt.subplots(
        1,
        len(groups),
        figsize=(width * len(groups), max(3.5, 0.6 * len(ys) + 2.0)),
        squeeze=False,
        constrained_layout=True,
    )
    image: Any = None
    for ax, (title, group) in zip(axes[0], groups, strict=True):
        share = [[math.nan] * len(xs) for _ in ys]
        for i, yv in enumerate(ys):
            for j, xv in enumerate(xs):
                cell = [r for r in group if r.get(x) == xv and r.get(y) == yv]
                if not cell:
                    continue
                passed = sum(1 for r in cell if outcome(r) == "pass")
                share[i][j] = passed / len(cell)
                ax.text(j, i, f"{passed}/{len(cell)}", ha="center", va="center", fontsize=8)
        image = ax.imshow(share, cmap="RdYlGn", vmin=0.0, vmax=1.0, origin="lower", aspect="auto")
        ax.set_xticks(range(len(xs)), [_label(v) for v in xs])
        ax.set_yticks(range(len(ys)), [_label(v) for v in ys])
        ax.set_xlabel(x)
        ax.set_ylabel(y)
        ax.set_title(f"{title}: passed / runs")
    fig.colorbar(image, ax=list(axes[0]), label="share passed")
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def plot_esp(rows: Sequence[Row], path: Path) -> Path:
    """Bars of the runs' outcomes, ESP off against on."""
    import matplotlib.pyplot as plt

    groups = _groups(rows)
    colors = {"pass": "tab:green", "fail": "tab:red", "no verdict": "tab:gray", "error": "black"}
    fig, ax = plt.subplots(figsize=(6.0, 4.0), constrained_layout=True)
    step = 1.0 / (len(OUTCOMES) + 1)
    for k, name in enumerate(OUTCOMES):
        counts = [sum(1 for r in group if outcome(r) == name) for _, group in groups]
        spots = [g + (k - (len(OUTCOMES) - 1) / 2) * step for g in range(len(groups))]
        bars = ax.bar(spots, counts, step, label=name, color=colors[name])
        ax.bar_label(bars, fontsize=8)
    ax.set_xticks(range(len(groups)), [title for title, _ in groups])
    ax.set_ylabel("runs")
    ax.set_title(f"{len(rows)} runs by outcome")
    ax.legend()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def plot_metrics(rows: Sequence[Row], path: Path) -> Path | None:
    """A histogram per metric, ESP off and on overlaid; None when no run has metrics."""
    import matplotlib.pyplot as plt

    names: dict[str, int] = {}
    for row in rows:
        for key, value in row.items():
            if key.startswith("m.") and _finite(value):
                names[key] = names.get(key, 0) + 1
    if not names:
        return None
    chosen = sorted(names, key=lambda n: (-names[n], n))[:MAX_METRICS]
    chosen.sort()
    cols = min(4, len(chosen))
    lines = math.ceil(len(chosen) / cols)
    fig, axes = plt.subplots(
        lines, cols, figsize=(4.0 * cols, 3.0 * lines), squeeze=False, constrained_layout=True
    )
    for ax, name in zip(axes.flat, chosen, strict=False):
        every = [float(v) for v in (r.get(name) for r in rows) if _finite(v)]  # type: ignore[arg-type]
        low, high = min(every), max(every)
        bins = min(20, max(1, len(every)))
        span = (low, high) if high > low else (low - 0.5, high + 0.5)
        for title, group in _groups(rows):
            values = [float(v) for v in (r.get(name) for r in group) if _finite(v)]  # type: ignore[arg-type]
            if values:
                ax.hist(values, bins=bins, range=span, alpha=0.6, label=title)
        ax.set_title(name[2:], fontsize=9)
        ax.tick_params(labelsize=8)
        ax.legend(fontsize=7)
    for ax in list(axes.flat)[len(chosen) :]:
        ax.set_visible(False)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
