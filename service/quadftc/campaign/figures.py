"""A campaign's figures: tolerance maps over two of its dimensions, and the outcome counts.

A map over two dimensions with few values each (grids) is a table of cells, each coloured by the
fraction of its flights that were tolerated (tracked or recovered), with the count written in
it; over drawn values it is a scatter of the flights coloured by outcome.
"""

from __future__ import annotations

import functools
import itertools
import re
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

from quadftc.campaign.verdict import OUTCOMES

TOLERATED = ("tracked", "recovered")
COLOURS = {"tracked": "#2b8a3e", "recovered": "#74b816", "degraded": "#f08c00", "lost": "#c92a2a"}
MAX_CELLS = 16  # a dimension with more distinct values than this is drawn as a scatter
MAX_MAPS = 6
DPI = 100


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def map_pairs(columns: list[str], asked: list[tuple[str, str]]) -> list[tuple[str, str]]:
    """The maps to draw: the pairs the campaign asks for, else every pair of varied columns."""
    if asked:
        missing = sorted({c for pair in asked for c in pair} - set(columns))
        if missing:
            raise ValueError(f"maps name unknown dimension(s) {', '.join(missing)}; known: {', '.join(columns)}")
        return list(asked)
    return list(itertools.combinations(columns, 2))[:MAX_MAPS]


def file_name(x: str, y: str) -> str:
    safe = re.sub(r"[^A-Za-z0-9_.-]+", "_", f"{x}__{y}")
    return f"map_{safe}.png"


def tolerance_map(rows: list[dict[str, Any]], x: str, y: str):
    xs, ys = sorted({r[x] for r in rows}, key=_order), sorted({r[y] for r in rows}, key=_order)
    if len(xs) <= MAX_CELLS and len(ys) <= MAX_CELLS:
        return _cells(rows, x, y, xs, ys)
    return _scatter(rows, x, y)


def _order(v: Any) -> tuple[int, Any]:
    return (0, v) if isinstance(v, (int, float)) else (1, str(v))


def _cells(rows: list[dict[str, Any]], x: str, y: str, xs: list[Any], ys: list[Any]):
    import numpy as np

    plt = _pyplot()
    frac = np.full((len(ys), len(xs)), np.nan)
    fig, ax = plt.subplots(figsize=(1.2 + 0.9 * len(xs), 1.2 + 0.6 * len(ys)), constrained_layout=True)
    for (i, yv), (j, xv) in itertools.product(enumerate(ys), enumerate(xs)):
        cell = [r for r in rows if r[x] == xv and r[y] == yv]
        if cell:
            ok = sum(r["outcome"] in TOLERATED for r in cell)
            frac[i, j] = ok / len(cell)
            ax.text(j, i, f"{ok}/{len(cell)}", ha="center", va="center", fontsize=8)
    image = ax.imshow(frac, cmap="RdYlGn", vmin=0.0, vmax=1.0, origin="lower", aspect="auto")
    ax.set_xticks(range(len(xs)), [f"{v:g}" if isinstance(v, float) else str(v) for v in xs])
    ax.set_yticks(range(len(ys)), [f"{v:g}" if isinstance(v, float) else str(v) for v in ys])
    ax.set_xlabel(x)
    ax.set_ylabel(y)
    fig.colorbar(image, ax=ax, label="tolerated fraction")
    ax.set_title("tolerated flights / flights")
    return fig


def _scatter(rows: list[dict[str, Any]], x: str, y: str):
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 4.5), constrained_layout=True)
    for name in OUTCOMES:
        got = [r for r in rows if r["outcome"] == name]
        if got:
            ax.scatter([r[x] for r in got], [r[y] for r in got], s=14, c=COLOURS[name], label=f"{name} ({len(got)})")
    ax.set_xlabel(x)
    ax.set_ylabel(y)
    ax.legend(fontsize=8)
    ax.set_title("outcome of each flight")
    return fig


def outcome_counts(rows: list[dict[str, Any]]):
    plt = _pyplot()
    counts = Counter(r["outcome"] for r in rows)
    fig, ax = plt.subplots(figsize=(5, 3), constrained_layout=True)
    bars = ax.bar(OUTCOMES, [counts.get(o, 0) for o in OUTCOMES], color=[COLOURS[o] for o in OUTCOMES])
    ax.bar_label(bars)
    ax.set_ylabel("flights")
    ax.set_title(f"outcomes of {len(rows)} flights")
    return fig


def draw(folder: Path, rows: list[dict[str, Any]], columns: list[str], asked: list[tuple[str, str]]) -> list[str]:
    """Every figure into `folder`; their file names."""
    plt = _pyplot()
    made = []
    figures: list[tuple[str, Callable[[], Any]]] = [("outcomes.png", functools.partial(outcome_counts, rows))]
    for x, y in map_pairs(columns, asked):
        figures.append((file_name(x, y), functools.partial(tolerance_map, rows, x, y)))
    for name, make in figures:
        fig = make()
        fig.savefig(folder / name, dpi=DPI)
        plt.close(fig)
        made.append(name)
    return made
