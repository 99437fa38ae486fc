"""The shipped navigation behaviors do what their names say, on layouts they never
saw: wall-follow goes round the arena counter-clockwise near the walls,
circumnavigate circles an obstacle, figure-eight alternates round its two targets."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from hfa_marl import Runner, load_library
from hfa_marl.envs.config import Layout
from hfa_marl.envs.world import ForagingWorld


@pytest.fixture(scope="module")
def lib():
    return load_library()


def trace(h, world, *, bind=None, ticks=1000, seed=0):
    obs = world.reset(seed)
    r = Runner(h, world, bind=bind)
    r.reset(seed)
    pts, paths = [], []
    for _ in range(ticks):
        obs, *_ = world.step(np.array([r.step(obs[0])]))
        pts.append(world.positions[0].copy())
        paths.append(r.path()[0])
    return np.array(pts), paths


def turns(pts, centre):
    a = np.unwrap(np.arctan2(pts[:, 1] - centre[1], pts[:, 0] - centre[0]))
    return (a[-1] - a[0]) / (2 * np.pi)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_wall_follow_goes_round_counter_clockwise_near_the_walls(lib, seed):
    world = ForagingWorld(n_agents=1, n_food_patches=0)
    pts, _ = trace(lib["wall-follow"], world, seed=seed)
    near = np.minimum.reduce([pts[:, 0], pts[:, 1], 100 - pts[:, 0], 100 - pts[:, 1]])
    assert turns(pts[200:], (50, 50)) > 1.0  # over a lap in 800 ticks
    assert np.mean(near <= 10) > 0.8


@pytest.mark.parametrize("seed", [0, 1])
def test_circumnavigate_circles_an_obstacle(lib, seed):
    rng = np.random.default_rng(seed)
    c = rng.uniform(40, 60, 2)
    lay = Layout(
        station=(5, 5),
        obstacles=((float(c[0]), float(c[1]), 9.0),),
        agents={"positions": ((float(c[0]), float(c[1]) - 14),), "headings": (np.pi,)},
    )
    pts, _ = trace(
        lib["circumnavigate"], ForagingWorld(n_agents=1, layout=lay), seed=seed
    )
    assert turns(pts, c) < -3  # clockwise, obstacle on the right
    assert np.hypot(*(pts - c).T).max() < 25


@pytest.mark.parametrize("seed", [0, 1])
def test_figure_eight_alternates_round_both_targets(lib, seed):
    lay = Layout(
        station=(5, 5), waypoints={"waypoint-1": (35, 50), "waypoint-2": (65, 50)}
    )
    pts, paths = trace(
        lib["figure-eight"],
        ForagingWorld(n_agents=1, layout=lay),
        bind={"A": "waypoint-1", "B": "waypoint-2"},
        ticks=1500,
        seed=seed,
    )
    switches = sum(a != b for a, b in itertools.pairwise(paths))
    assert switches >= 10
    late = pts[300:]
    assert late[:, 0].min() < 32 and late[:, 0].max() > 68  # round both, not one
    assert turns(late[np.array(paths[300:]) == "orbit-left"], (35, 50)) > 1
