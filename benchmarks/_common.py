"""Helpers shared by the benchmark scripts (not a benchmark itself).

The scripts are run as files (``python benchmarks/groups.py``), so Python puts this
folder on ``sys.path`` and ``import _common`` finds this module.
"""

from __future__ import annotations

import importlib.util
import os
import platform
import statistics
import time
from collections.abc import Callable
from pathlib import Path
from types import ModuleType

import numpy as np

HERE = Path(__file__).resolve().parent


def machine_line() -> str:
    """Python, numpy, cores and the load averages (1, 5, 15 min): the machine is
    shared, so every figure should be read beside the load it was measured under."""
    one, five, fifteen = os.getloadavg()
    return (
        f"python {platform.python_version()}, numpy {np.__version__}, "
        f"{os.cpu_count()} cores, load average {one:.2f} / {five:.2f} / {fifteen:.2f} "
        "(1 / 5 / 15 min)"
    )


def load_env_benchmark() -> ModuleType:
    """``benchmarks/env.py`` as a module, to reuse its MAgent2 setup unchanged."""
    spec = importlib.util.spec_from_file_location("_bench_env", HERE / "env.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def blocks(tick: Callable[[], None], ticks: int, n_blocks: int) -> list[float]:
    """Seconds per tick of ``n_blocks`` consecutive blocks of ``ticks`` calls."""
    out = []
    for _ in range(n_blocks):
        t0 = time.perf_counter()
        for _ in range(ticks):
            tick()
        out.append((time.perf_counter() - t0) / ticks)
    return out


def spread(values: list[float]) -> str:
    """``median (min-max)`` of per-block figures, as percent deviations."""
    med = statistics.median(values)
    lo, hi = min(values), max(values)
    return f"{(lo / med - 1) * 100:+.0f}%/{(hi / med - 1) * 100:+.0f}%"
