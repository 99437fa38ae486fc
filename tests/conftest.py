"""Shared fixtures: a tiny world that is only a column table and an action list."""

from __future__ import annotations

import os

import matplotlib
import pytest

os.environ.setdefault("MPLBACKEND", "Agg")
matplotlib.use("Agg")


class TableWorld:
    """The least a world must offer an HFA: named columns and atomic actions."""

    columns = (
        "x",
        "distance-to(station)",
        "angle-to(station)",
        "distance-to(food)",
        "angle-to(food)",
        "flag",
    )
    column_kinds = (
        "continuous",
        "continuous",
        "toroidal",
        "continuous",
        "toroidal",
        "categorical",
    )
    actions = ("forward", "rotate-left", "rotate-right", "idle")


@pytest.fixture
def world() -> TableWorld:
    return TableWorld()
