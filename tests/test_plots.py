"""Offscreen plots: each renders to a real PNG (or GIF), draws what its data says,
and none touches pyplot."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from matplotlib.collections import LineCollection, PathCollection
from matplotlib.patches import FancyArrowPatch
from PIL import Image, ImageSequence

from hfa_marl import Group, Tree, load_library
from hfa_marl.analysis.plots import (
    RunRecord,
    animate_run,
    plot_heatmap,
    plot_hfa,
    plot_sample_efficiency,
    plot_snapshot,
    plot_tree,
    plot_yield,
    record_run,
)
from hfa_marl.display import hierarchy, transition_edges, tree_rules
from hfa_marl.envs import ForagingWorld, HandCodedForager


@pytest.fixture(scope="module")
def forage(tmp_path_factory):
    from hfa_marl.envs.lessons import train_forage_hierarchy

    path = tmp_path_factory.mktemp("lib")
    train_forage_hierarchy(0).save(path)
    return load_library(path)["forage"]


def saved(fig, path: Path, min_size=(300, 200)) -> Image.Image:
    fig.savefig(path)
    img = Image.open(path)
    img.load()
    assert img.format == "PNG"
    assert img.size[0] >= min_size[0] and img.size[1] >= min_size[1]
    assert path.stat().st_size > 5_000
    assert len(np.unique(np.asarray(img.convert("L")))) > 8  # not a blank canvas
    return img


def fake_records():
    rng = np.random.default_rng(0)
    return [{"behavior": b, "n_agents": n, "seed": s,
             "yield": float(rng.integers(0, 100)), "yield_per_agent": 1.0}
            for b in ("forage", "hand-coded", "random") for n in (10, 100, 1000)
            for s in range(4)]


def _mean_lines(ax, names):
    return [line for line in ax.get_lines() if line.get_label() in names]


def test_yield_plot_has_a_line_per_behavior_and_a_dot_per_episode(tmp_path):
    recs = fake_records()
    fig = plot_yield(recs)
    ax = fig.axes[0]
    lines = _mean_lines(ax, {"forage", "hand-coded", "random"})
    assert len(lines) == 3
    assert all(len(line.get_xdata()) == 3 for line in lines)
    forage_mean = [np.mean([r["yield"] for r in recs if r["behavior"] == "forage"
                            and r["n_agents"] == n]) for n in (10, 100, 1000)]
    assert np.allclose(lines[0].get_ydata(), forage_mean)
    dots = sum(len(c.get_offsets()) for c in ax.collections
               if isinstance(c, PathCollection))
    assert dots == len(recs)
    assert ax.get_xscale() == "log"
    saved(fig, tmp_path / "yield.png")


def test_plots_draw_into_a_given_axes(tmp_path):
    from hfa_marl.analysis.plots import new_figure

    fig = new_figure((10, 4))
    left, right = fig.subplots(1, 2)
    assert plot_yield(fake_records(), ax=left) is fig
    assert plot_yield(fake_records(), ax=right, value="yield_per_agent") is fig
    assert right.get_ylabel() == "yield per agent"
    saved(fig, tmp_path / "two.png")


def test_sample_efficiency_curves(tmp_path):
    recs = [{"method": m, "examples": e, "relative_yield": e / 100 + 0.01 * s}
            for m in ("hierarchy", "flat") for e in (5, 20, 50, 100) for s in range(3)]
    fig = plot_sample_efficiency(recs)
    ax = fig.axes[0]
    assert len(_mean_lines(ax, {"hierarchy", "flat"})) == 2
    assert sum(len(c.get_offsets()) for c in ax.collections
               if isinstance(c, PathCollection)) == len(recs)
    saved(fig, tmp_path / "se.png")
    with pytest.raises(ValueError, match="no 'method' field"):
        plot_sample_efficiency([{"examples": 1, "relative_yield": 1}])


def test_record_run_snapshot_and_heatmap(tmp_path):
    world = ForagingWorld(n_agents=12)
    forager = HandCodedForager(world.columns, world.actions, capacity=5,
                               no_food_distance=world.no_food_distance)
    run = record_run(world, forager, 150, seed=2)
    assert run.positions.shape == (151, 12, 2)
    assert run.total_yield == world.food_ledger()["deposited"]
    fig = plot_snapshot(world, run, max_trails=5)
    ax = fig.axes[0]
    (trails,) = [c for c in ax.collections if isinstance(c, LineCollection)]
    assert len(trails.get_segments()) == 5
    (agents,) = [c for c in ax.collections if isinstance(c, PathCollection)]
    assert len(agents.get_offsets()) == 12
    saved(fig, tmp_path / "snap.png")
    fig = plot_heatmap(run, bins=20)
    (im,) = fig.axes[0].get_images()
    assert im.get_array().shape == (20, 20)
    assert np.expm1(im.get_array()).sum() == pytest.approx(151 * 12)
    saved(fig, tmp_path / "heat.png")
    with pytest.raises(ValueError, match="arena_size"):
        plot_heatmap(run.positions)


def test_state_diagram_draws_an_arrow_per_edge(forage, tmp_path):
    fig = plot_hfa(forage)
    levels = hierarchy(forage)
    assert [ax.get_title() for ax in fig.axes] == ["forage", "harvest", "deposit",
                                                   "go-to(A)"]
    for ax, h in zip(fig.axes, levels, strict=True):
        pairs = {(e.source, e.target) for e in transition_edges(h)}
        arrows = [p for p in ax.patches if isinstance(p, FancyArrowPatch)]
        assert {a.get_gid() for a in arrows} == {f"edge:{s}->{t}" for s, t in pairs}
    texts = [t.get_text() for t in fig.axes[0].texts]
    assert "done" in texts  # forage: harvest -> deposit when harvest is done
    assert any("▸" in t for t in texts)  # states that run a child
    saved(fig, tmp_path / "states.png", (1000, 1000))
    alone = plot_hfa(forage, children=False)
    assert len(alone.axes) == 1
    saved(alone, tmp_path / "forage.png")


def test_tree_drawing_has_a_box_per_reachable_leaf(forage, tmp_path):
    goto = hierarchy(forage)[-1]
    (state, tree), *_ = [(s.name, t.tree) for s, t in zip(goto.states, goto.transitions,
                                                         strict=True)
                         if isinstance(t, Tree)]
    fig = plot_tree(tree, [f.name for f in goto.features], title=state)
    ax = fig.axes[0]
    leaves = [t for t in ax.texts if t.get_gid() == "tree-leaf"]
    reachable = [r for r in tree_rules(tree, [f.name for f in goto.features])
                 if r.possible]
    assert len(leaves) == len(reachable)
    saved(fig, tmp_path / "tree.png")


def test_gif_of_a_run(forage, tmp_path):
    world = ForagingWorld(n_agents=8)
    run = record_run(world, Group(forage, world), 30, seed=0, frame_every=10,
                     frame_size=160)
    assert len(run.frames) == 4  # at reset, then ticks 10, 20, 30
    path = animate_run(run, tmp_path / "run.gif", fps=5)
    img = Image.open(path)
    assert img.format == "GIF"
    assert sum(1 for _ in ImageSequence.Iterator(img)) == 4
    with pytest.raises(ValueError, match="at least one frame"):
        animate_run(RunRecord(run.positions, run.rewards, 100.0), tmp_path / "x.gif")


def test_plots_never_import_pyplot(tmp_path):
    code = (
        "import sys\n"
        "from hfa_marl.analysis.plots import plot_yield\n"
        "fig = plot_yield([{'behavior': 'a', 'n_agents': 1, 'yield': 2}])\n"
        f"fig.savefig({str(tmp_path / 'p.png')!r})\n"
        "assert 'matplotlib.pyplot' not in sys.modules, 'pyplot was imported'\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
