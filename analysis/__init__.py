"""Batch evaluation, records, plots and the demo (``hfa_marl.analysis``).

Plots draw on ``matplotlib.figure.Figure`` with the Agg canvas, so they work
offscreen and never touch a display or pyplot. They are imported on first use
(``from hfa_marl.analysis import plot_yield``), so evaluation workers, which import
this package, do not load matplotlib.
"""

from __future__ import annotations

from typing import Any

from hfa_marl.analysis.evaluate import (
    BASELINES,
    HAND_CODED,
    RANDOM,
    Episode,
    EvaluationError,
    evaluate,
)
from hfa_marl.analysis.records import (
    RecordsError,
    format_table,
    incomplete_reason,
    load_records,
    save_records,
    summarize,
)

_PLOTS = (
    "RunRecord",
    "animate_run",
    "plot_heatmap",
    "plot_hfa",
    "plot_sample_efficiency",
    "plot_snapshot",
    "plot_tree",
    "plot_yield",
    "record_run",
)

__all__ = [
    "BASELINES",
    "HAND_CODED",
    "RANDOM",
    "Episode",
    "EvaluationError",
    "RecordsError",
    "evaluate",
    "format_table",
    "incomplete_reason",
    "load_records",
    "run_demo",
    "save_records",
    "summarize",
    *_PLOTS,
]


def __getattr__(name: str) -> Any:
    if name in _PLOTS:
        from hfa_marl.analysis import plots

        return getattr(plots, name)
    if name == "run_demo":
        from hfa_marl.analysis.demo import run_demo

        return run_demo
    raise AttributeError(f"module 'hfa_marl.analysis' has no attribute {name!r}")
