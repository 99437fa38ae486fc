"""foraging_v0: harvest food from patches and deposit it at the home station.

The foraging testbed of "Learn to Behave! Rapid Training of Behavior Automata"
(section 5), as a PettingZoo ``ParallelEnv`` for thousands of agents on a batched
numpy core::

    from hfa_marl.envs import foraging_v0

    env = foraging_v0.parallel_env(n_agents=100, render_mode="rgb_array")
    observations, infos = env.reset(seed=42)
    while env.agents:
        actions = {a: env.action_space(a).sample() for a in env.agents}
        observations, rewards, terminations, truncations, infos = env.step(actions)
    env.close()

``foraging_v0.env(**kw)`` is the AEC form (``parallel_to_aec``).
``env.unwrapped.world`` is the batched core
(:class:`~hfa_marl.envs.world.ForagingWorld`): ``world.reset(seed) -> obs`` and
``world.step(actions) -> (obs, rewards, terminations, truncations)`` on arrays for
all agents at once; the dict API is a thin adapter over it.

| | |
|---|---|
| Import | ``from hfa_marl.envs import foraging_v0`` |
| Actions | Discrete(6) |
| Parallel API | Yes |
| Agents | ``agent_0`` ... ``agent_{n-1}`` (``n_agents``, default 10) |
| Observation shape | (d,) float32, d = 12 + 2 x waypoints (+ 2 with ``sense_agents``) |
| Observation values | see the column table; every value lies in the ``Box`` |

The world
---------
A bounded square arena ``[0, arena_size]^2`` with walls, a home station (a disk of
``station_radius``), food patches (disks of ``patch_radius``, each holding an integer
amount of food that depletes as agents load from it), optional circular obstacles and
optional named waypoints (for figure-eight and path tracing). Each agent has a
position (a point), a heading (radians in [-pi, pi), 0 along +x, counter-clockwise
positive) and stored food in [0, ``capacity``]. Agents do not collide with each other.

Actions (the atomic behaviors, in this order)
---------------------------------------------
0 ``forward``: move ``speed`` along the heading. A move that would leave the arena
  is clamped to the wall (the agent slides along it); a move that would end inside an
  obstacle is cancelled (the agent stays where it was). Moves are checked at their end
  point, so keep ``speed`` below the obstacles' diameter.
1 ``rotate-left``: heading += ``turn_rate`` (counter-clockwise).
2 ``rotate-right``: heading -= ``turn_rate``.
3 ``load-food``: take one unit from the patch under the agent into its store, if that
  patch has food and the store has room. The patch under an agent is the one that
  contains it and still has food (the nearest centre if several). When more agents
  load from a patch in one tick than it holds, its last units go to loaders ranked by
  a random priority drawn from the world's generator: a patch never gives more than it
  holds.
4 ``unload-food``: empty the store into the station, if the agent is inside it
  (distance to the station's centre <= ``station_radius``).
5 ``idle``: nothing.

An action that cannot take effect does nothing. An action outside Discrete(6) raises
``ValueError`` naming the agent and the value; so does a missing action for a live
agent. All actions of a tick take effect simultaneously, from the state at its start.

Rewards
-------
The food units the agent unloaded at the station this step. Their sum over agents and
steps is the foraging yield. ``env.unwrapped.food_ledger()`` returns
``{"in_patches", "carried", "deposited"}``, whose sum never changes while
``regrowth`` is 0.

Termination and truncation
--------------------------
No agent ever terminates. All agents truncate together at step ``max_cycles`` and
leave ``env.agents``; a further ``step`` returns empty dicts.

Observation columns
-------------------
One flat ``Box`` of named feature columns, each a feature applied to a ground target.
``env.unwrapped.columns`` lists them in order and ``env.unwrapped.column_kinds``
gives each its feature kind (``hfa_marl.features.FeatureKind`` values), so an HFA can
be grounded against the table. Distances are to the target's centre. Angles are
toroidal: the bearing of the target relative to the heading, in [-pi, pi), positive
to the left (float32: ``-3.1415927 <= angle < 3.1415927``).

``distance-to(station)`` (continuous)
    Distance to the station's centre.
``angle-to(station)`` (toroidal)
    Bearing of the station.
``inside-station`` (categorical)
    1.0 if distance-to(station) <= station_radius, else 0.0.
``distance-to(nearest-food)`` (continuous)
    Distance to the centre of the nearest patch that still has food. **With no food
    left**: ``2 * sqrt(2) * arena_size`` (``world.no_food_distance``, a finite
    sentinel larger than any real distance).
``angle-to(nearest-food)`` (toroidal)
    Bearing of that patch. **With no food left**: 0.0.
``food-below-me`` (continuous)
    Food units in the patch under the agent; 0.0 when it is in no patch with food
    (so always 0.0 with no food left).
``food-stored-in-me`` (continuous)
    Food units the agent carries, 0 .. capacity.
``distance-to(<waypoint>)``, ``angle-to(<waypoint>)`` (continuous, toroidal)
    For each waypoint, in order (default names ``waypoint-1``, ``waypoint-2``, ...).
``range-ahead``, ``range-ahead-left``, ``range-ahead-right``, ``range-left``,
``range-right`` (continuous)
    Distance along a ray at 0, +pi/4, -pi/4, +pi/2, -pi/2 rad from the heading to
    the nearest wall or obstacle, capped at ``sensor_range``.
``distance-to(nearest-agent)``, ``angle-to(nearest-agent)`` (continuous, toroidal)
    Only with ``sense_agents=True``: the nearest other agent (a k-d tree query per
    tick). With no other agent: ``no_food_distance`` and 0.0.

Bounds of the ``Box``: distances ``[0, 2 * sqrt(2) * arena_size]``, angles
``[-pi, pi]`` (float32), ``inside-station`` ``[0, 1]``, ``food-below-me``
``[0, largest initial patch amount]``, ``food-stored-in-me`` ``[0, capacity]``,
ranges ``[0, sensor_range]``.

Arguments
---------
``parallel_env(render_mode=None, **kw)`` and ``env(render_mode=None, **kw)`` take the
fields of :class:`~hfa_marl.envs.config.ForagingConfig` (``env.unwrapped.config``, a
frozen dataclass). Invalid values raise ``ValueError`` naming the parameter; unknown
names raise ``TypeError`` listing the known ones.

| argument | default | meaning |
|---|---|---|
| ``n_agents`` | 10 | number of agents |
| ``arena_size`` | 100.0 | side of the square arena |
| ``n_food_patches`` | 6 | patches in a drawn layout |
| ``food_per_patch`` | 20 | food units of each patch in a drawn layout |
| ``patch_radius`` | 4.0 | radius of every patch |
| ``station_radius`` | 5.0 | radius of the station |
| ``capacity`` | 5 | food units an agent can carry |
| ``speed`` | 1.0 | distance of one ``forward`` |
| ``turn_rate`` | pi/8 | radians of one rotation, in (0, pi] |
| ``n_obstacles`` | 0 | obstacles in a drawn layout |
| ``obstacle_radius`` | 5.0 | radius of drawn obstacles |
| ``n_waypoints`` | 0 | waypoints in a drawn layout (``waypoint-1`` ...) |
| ``sensor_range`` | 20.0 | cap of the range sensors |
| ``sense_agents`` | False | add the nearest-agent columns |
| ``regrowth`` | 0.0 | food units per tick each patch regains, up to its start |
| ``max_cycles`` | 1000 | steps before truncation |
| ``layout`` | None | an explicit :class:`~hfa_marl.envs.config.Layout`, else drawn |

Layouts: given explicitly (``layout=Layout(station=(x, y), patches=((x, y, amount),
...), obstacles=((x, y, r), ...), waypoints={"waypoint-1": (x, y)}, agents={
"positions": ..., "headings": ..., "stored": ...})``, then the ``n_*`` counts and
``food_per_patch`` are not used), or drawn from the reset seed: station, patches and
obstacles wholly inside the arena and not overlapping each other or the station
(obstacles keep a gap of ``2 * speed``), waypoints outside obstacles, agents at
uniformly random positions outside obstacles with uniformly random headings and
nothing stored. All randomness comes from one ``np.random.Generator`` seeded in
``reset``: the same seed gives the same trajectory under the same actions.
``reset(seed=None)`` continues the current generator.

Trainers can put agents into situations with ``world.place(i, position=, heading=,
stored=)`` (``i`` an index or an array of indices) and read ``world.observe()``.

Rendering
---------
``render_mode="rgb_array"``: ``render()`` returns an (H, W, 3) uint8 frame (arena,
station, patches shaded by amount, obstacles, waypoints, agents with headings, a
legend), drawn on matplotlib's Agg canvas: no display needed. ``"human"``: a
matplotlib window, updated every step, when a display and an interactive backend
exist; otherwise a warning (once) and nothing is shown.

Version history
---------------
* v0: initial release.
"""

from __future__ import annotations

from typing import Any

from pettingzoo import AECEnv
from pettingzoo.utils.conversions import parallel_to_aec

from hfa_marl.envs.config import ForagingConfig, Layout
from hfa_marl.envs.foraging import ForagingEnv

__all__ = ["ForagingConfig", "ForagingEnv", "Layout", "env", "parallel_env"]


def parallel_env(render_mode: str | None = None, **kwargs: Any) -> ForagingEnv:
    """The foraging world as a PettingZoo ``ParallelEnv``."""
    return ForagingEnv(render_mode=render_mode, **kwargs)


def env(render_mode: str | None = None, **kwargs: Any) -> AECEnv:
    """The foraging world as a PettingZoo ``AECEnv`` (through ``parallel_to_aec``)."""
    return parallel_to_aec(parallel_env(render_mode=render_mode, **kwargs))
