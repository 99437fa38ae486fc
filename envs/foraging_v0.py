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
| Observation shape | (d,) float32, d = 12 + 2 x waypoints (+5 sense_agents, +1 sight) |
| Observation values | see the column table; every value lies in the ``Box`` |
| State | ``env.state()``: (4n + 3P + 3K + 2W + 5,) float32 in ``env.state_space`` |

The world
---------
A bounded square arena ``[0, arena_size]^2`` with walls, a home station (a disk of
``station_radius``), food patches (disks of ``patch_radius``, each holding an integer
amount of food that depletes as agents load from it), optional circular obstacles and
optional named waypoints (for figure-eight and path tracing). Each agent has a
position, a heading (radians in [-pi, pi), 0 along +x, counter-clockwise positive)
and stored food in [0, ``capacity``].

Bodies. By default (``agent_radius=0``) agents are points that pass through each
other. With ``agent_radius > 0`` they are disks that do not overlap: after every
step no two centres are closer than ``2 * agent_radius`` less 1% of the radius
(float32 slack), every centre is inside the arena and outside the obstacles (walls
and obstacles hold the centre, as for points). Reset draws agents at random
positions and redraws those that overlap; it raises ``ValueError`` when the bodies
would cover more than 45% of the free arena, and an explicit layout or
``world.place`` that makes bodies overlap is refused. See ``forward`` for how a
blocked move resolves.

Sight. ``sight_range`` (default ``inf``: everything is seen) limits what an agent
senses of food and of other agents: a patch or an agent is seen when its centre is
within ``sight_range`` (inclusive) of the agent's. It does not limit touch
(``food-below-me``, loading, unloading), the station, the waypoints or the range
sensors: ``sensor_range`` stays the cap of the wall and obstacle rays, a separate
sense.

Neighbours. Collisions, ``nearest-agent`` and the crowd columns share one uniform
neighbour grid (``hfa_marl.envs.grid``: agents sorted by cell into cells at least as
wide as the radius, each pair met once in a compiled loop). The world's step and
observation are compiled too (numba, imported by a world's first reset; the first
run after an install compiles the kernels, later processes load them from numba's
cache).

Observations. Each agent's observation is a float32 row of the step's one fresh
observation array (a view, not a copy: the world never writes into it again, so a
kept row stays as it was). Rows are strided (the array is column-major), so code that
needs contiguous memory (``np.frombuffer``, ``.view`` to another dtype, ctypes)
should take ``np.ascontiguousarray(obs[agent])``.

Actions (the atomic behaviors, in this order)
---------------------------------------------
0 ``forward``: move ``speed`` along the heading. A move that would leave the arena
  is clamped to the wall (the agent slides along it); a move that would end inside an
  obstacle is cancelled (the agent stays where it was). Moves are checked at their end
  point, so keep ``speed`` below the obstacles' diameter.
  **With bodies** (``agent_radius > 0``), once every agent has moved so, overlaps are
  resolved in 4 rounds of pairwise separation: each overlapping pair that has an
  agent that moved or was pushed this tick is pushed apart along the line between
  their centres, each body by half the overlap (pushes from several pairs add up); a
  push is clamped to the walls and to ``agent_radius`` per coordinate per tick, and a
  push into an obstacle is undone. Any agent still overlapping another after the
  rounds goes back to where it was at the start of the tick (both agents of a pair,
  if both moved), repeatedly until no overlap remains (after 32 such passes, every
  agent that moved goes back). So a blocked agent stays put or slides aside, a
  resting agent can be pushed (at most ``agent_radius`` a tick), and the outcome is
  symmetric: it does not depend on the agents' indices. The work is bounded: a jam of
  thousands at the station costs the pairs it holds, no more.
1 ``rotate-left``: heading += ``turn_rate`` (counter-clockwise).
2 ``rotate-right``: heading -= ``turn_rate``.
3 ``load-food``: take one unit from the patch under the agent into its store, if that
  patch has food and the store has room. The patch under an agent is the one that
  contains it and still has food (explicit layouts, like drawn ones, cannot overlap
  patches; the nearest centre would decide). When more agents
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
leave ``env.agents``. A further ``step`` (before the next ``reset``) does nothing and
returns five empty dicts, with PettingZoo's warning "step() called after all agents
are terminated or truncated" (what PettingZoo's converted envs and its
``OrderEnforcingWrapper`` do); ``step`` before the first ``reset`` raises.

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
    Distance to the centre of the nearest patch that still has food (with a finite
    ``sight_range``: the nearest such patch seen). **With no food left** (or none
    seen): ``2 * sqrt(2) * arena_size`` (``world.no_food_distance``, a finite
    sentinel larger than any real distance).
``angle-to(nearest-food)`` (toroidal)
    Bearing of that patch. **With no food left** (or none seen): 0.0.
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
    Only with ``sense_agents=True``: the nearest other agent, centre to centre (with
    a finite ``sight_range``: the nearest within sight). With no other agent (or
    none seen): ``no_food_distance`` and 0.0. A tie in distance goes to the lower
    agent index.
``agents-near-me`` (continuous)
    Only with ``sense_agents=True``: how many other agents have their centre within
    ``crowd_radius`` (inclusive; and within ``sight_range``), 0 .. n_agents - 1.
``distance-to(crowd)``, ``angle-to(crowd)`` (continuous, toroidal)
    Only with ``sense_agents=True``: the centroid of those agents. With none:
    ``no_food_distance`` and 0.0.
``food-in-sight`` (categorical)
    Only with a finite ``sight_range`` (the last column): 1.0 if a patch with food
    is seen, else 0.0.

The column order is the order above: with the defaults, today's 12 columns (plus 2
per waypoint); ``sense_agents`` appends 5, a finite ``sight_range`` appends 1, so
the default columns never move. ``nearest-agent`` and ``crowd`` are ground targets
like ``station`` (``config.RESERVED_TARGETS``).

Bounds of the ``Box``: distances ``[0, 2 * sqrt(2) * arena_size]``, angles
``[-pi, pi]`` (float32), ``inside-station`` and ``food-in-sight`` ``[0, 1]``,
``food-below-me`` ``[0, largest initial patch amount]``, ``food-stored-in-me``
``[0, capacity]``, ranges ``[0, sensor_range]``, ``agents-near-me``
``[0, n_agents - 1]``.

Arguments
---------
``parallel_env(render_mode=None, **kw)`` and ``env(render_mode=None, **kw)`` take the
fields of :class:`~hfa_marl.envs.config.ForagingConfig` (``env.unwrapped.config``, a
frozen dataclass). Invalid values raise ``ValueError`` naming the parameter; unknown
names raise ``TypeError`` listing the known ones. Values a run cannot carry are
refused with the limit: lengths (``arena_size``, ``speed``, ``sensor_range``,
``agent_radius``, ``crowd_radius``, a finite ``sight_range``) above 1e6 (positions
are float32), a ``speed`` under 64 float32 spacings of ``arena_size``,
``food_per_patch * n_food_patches`` (or a layout's total) at or above 2**53 (the
exact range of the food ledger), ``regrowth`` above 2**53, and an ``n_agents`` whose
arrays (estimated bytes per agent x n) exceed the machine's physical memory.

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
| ``sense_agents`` | False | add the nearest-agent and crowd columns |
| ``regrowth`` | 0.0 | food units per tick each patch regains, up to its start |
| ``max_cycles`` | 1000 | steps before truncation |
| ``agent_radius`` | 0.0 | radius of the agents' bodies (0: points that pass through) |
| ``sight_range`` | inf | how far food and other agents are seen (centre to centre) |
| ``crowd_radius`` | 5.0 | radius of ``agents-near-me`` and the ``crowd`` centroid |
| ``layout`` | None | an explicit :class:`~hfa_marl.envs.config.Layout`, else drawn |

Layouts: given explicitly (``layout=Layout(station=(x, y), patches=((x, y, amount),
...), obstacles=((x, y, r), ...), waypoints={"waypoint-1": (x, y)}, agents={
"positions": ..., "headings": ..., "stored": ...})``, then the ``n_*`` counts and
``food_per_patch`` are not used), or drawn from the reset seed: station, patches and
obstacles wholly inside the arena and not overlapping each other or the station
(obstacles keep a gap of ``2 * speed``), waypoints outside obstacles, agents at
uniformly random positions outside obstacles (and, with bodies, apart) with
uniformly random headings and nothing stored. An explicit layout is checked the
same way: an obstacle overlapping the station or a patch, a patch overlapping the
station or another patch, a patch not wholly inside the arena, a waypoint inside an
obstacle, an agent inside an obstacle or (with bodies) two agents overlapping each
raise ``ValueError`` naming the objects (``"patches[1] overlaps patches[0]"``). The
station may touch the walls. All randomness comes from one ``np.random.Generator``
seeded in ``reset``: the same seed gives the same trajectory under the same actions.
``reset(seed=None)`` continues the current generator.

Trainers can put agents into situations with ``world.place(i, position=, heading=,
stored=)`` (``i`` an index or an array of indices) and read ``world.observe()``.

State
-----
``env.state()`` is the global state for centralised critics (MAPPO, QMIX, ...): one
flat float32 array, a fresh one on every call, inside ``env.state_space`` (a
``Box``; the AEC form ``env()`` forwards both). With n agents, P patches, K obstacles
and W waypoints it is these blocks, in order (``env.unwrapped.state_layout`` maps
each name to its slice):

| block | length | values | bounds |
|---|---|---|---|
| ``t`` | 1 | ticks since reset | ``[0, max_cycles]`` |
| ``deposited`` | 1 | food units unloaded since reset | ``[0, all food]`` |
| ``regrowth_carry`` | 1 | the fraction of a regrown unit accumulated | ``[0, 1]`` |
| ``station`` | 2 | x, y | ``[0, arena_size]`` |
| ``patch_xy`` | 2P | x0, y0, x1, y1, ... | ``[0, arena_size]`` |
| ``patch_amounts`` | P | food units left in each patch | ``[0, largest at start]`` |
| ``obstacles`` | 3K | x0, y0, r0, x1, ... | ``[0, arena_size]``, r ``[0, largest]`` |
| ``waypoints`` | 2W | x, y of each, in column order | ``[0, arena_size]`` |
| ``agent_xy`` | 2n | x0, y0, x1, y1, ... (agent order) | ``[0, arena_size]`` |
| ``agent_headings`` | n | radians, as the world holds them | ``[-pi, pi]`` (float32) |
| ``agent_stored`` | n | food units each agent carries | ``[0, capacity]`` |

So ``s[env.unwrapped.state_layout["agent_xy"]].reshape(-1, 2)`` is the (n, 2)
positions. "All food" is the patches' initial total + ``n_agents * capacity`` +
``P * ceil(regrowth * max_cycles)``. The layout (station, patches, obstacles,
waypoints) is in the state because a drawn layout changes with every seed. This is
everything that defines the world's future given the actions and its generator;
the observation columns are functions of it (the sensing options of the world add
columns, never state). The bounds of ``t`` and ``deposited`` follow ``max_cycles``
(setting ``env.max_cycles`` makes a new ``state_space``). Values are float32: exact
up to 2^24. Two things can take the state outside its bounds, both outside the
PettingZoo API: ``world.place(stored=)`` (adds food) and stepping ``world`` past
``max_cycles`` directly.

Reset: seed and options
-----------------------
``reset(seed=None, options=None)``. ``seed`` is None or an int >= 0 (a numpy integer
will do; not a bool). A seed makes the world's generator afresh as
``np.random.default_rng(seed)``; ``seed=None`` continues it (from entropy on the
first reset). ``env.unwrapped.world_np_random`` is that generator.

``env.unwrapped.np_random`` is the env's generator for wrappers and users (SuperSuit's
and PettingZoo's frame skipping draw their random skip counts from it): ``reset(seed)``
makes it afresh from the same seed but as an independent stream
(``np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(0,)))``), so drawing
from it never changes the world's trajectory; ``reset(seed=None)`` continues it; read
before any seeded reset it is made from entropy. It can be replaced by assigning a
``np.random.Generator``.

Each agent has its own space objects: ``action_space(a)`` is a different
``Discrete(6)`` for each agent, the same object on every call, so seeding one
agent's space leaves the others alone. They are made on first request (100,000 agents
cost nothing until someone asks); ``observation_spaces`` and ``action_spaces`` are
lazy read-only mappings over them.

foraging_v0 takes no reset options: ``options`` is None or a dict. A key that names
an env parameter (``{"n_agents": 2}``, any field of ``ForagingConfig``, or
``render_mode``) raises ``ValueError`` naming it: those are fixed when the env is
made. Any other key is ignored with a ``UserWarning`` naming it (PettingZoo's own API
tests pass ``options={"options": 1}`` and expect ``reset`` to accept it).

Errors
------
Everything the dict API refuses, it refuses with a message that names the agent,
argument or key:

| misuse | error |
|---|---|
| ``step()`` or ``state()`` before the first ``reset()`` | ``RuntimeError`` |
| ``step(actions)`` with ``actions`` not a dict | ``TypeError`` |
| no action for a live agent | ``ValueError`` naming it (and any unknown key) |
| an action for an id not in ``env.agents`` (``"Agent_0"``) | ``ValueError`` naming it |
| a value that is not an action | ``ValueError``: ``"agent_1: action 'x' is ..."`` |
| ``observation_space(a)``, ``action_space(a)``, unknown ``a`` | ``UnknownAgentError`` |
| ``reset(seed=1.5)``, ``seed="abc"``, ``seed=True`` | ``TypeError`` naming ``seed`` |
| ``reset(seed=-1)`` | ``ValueError`` naming ``seed`` |
| ``reset(options={"n_agents": 2})`` | ``ValueError`` naming the key |
| ``reset(options=3)`` | ``TypeError`` |

``UnknownAgentError`` (``from hfa_marl.envs.foraging_v0 import UnknownAgentError``)
is a ``KeyError`` (what a dict of spaces would raise) whose message names the id.

An action is an int (Python or numpy) or an integral float (Python or numpy), in
``[0, 6)``; a 0-d numpy array of one counts as that number. Not actions: bools,
strings and bytes (``"3"``, ``b"1"``), None, nan, inf, fractions, out-of-range
numbers and sequences. The same values pass ``world.step`` in an array, except that
``world.step`` still takes a bool array as 0/1.

Rendering
---------
``render_mode="rgb_array"``: ``render()`` returns an (H, W, 3) uint8 frame (arena,
station, patches shaded by amount, obstacles, waypoints, agents with headings, a
legend), drawn on matplotlib's Agg canvas: no display needed. ``"human"``: a
matplotlib window, updated every step, when a display and an interactive backend
exist; otherwise a warning (once) and nothing is shown.

Version history
---------------
* v0: initial release. Since then, within v0 (no change to observations, rewards or
  dynamics): ``state()``/``state_space``, ``np_random``, one space object per agent,
  and errors for misuse (``step`` before ``reset``, unknown agents, reset seeds and
  options, string and bool actions) that were silently accepted or ignored.
"""

from __future__ import annotations

from typing import Any

from gymnasium.spaces import Box
from pettingzoo import AECEnv
from pettingzoo.utils.conversions import parallel_to_aec_wrapper
from pettingzoo.utils.wrappers import OrderEnforcingWrapper

from hfa_marl.envs.config import ForagingConfig, Layout
from hfa_marl.envs.foraging import ForagingEnv, UnknownAgentError

__all__ = [
    "ForagingAEC",
    "ForagingConfig",
    "ForagingEnv",
    "Layout",
    "UnknownAgentError",
    "env",
    "parallel_env",
]


def parallel_env(render_mode: str | None = None, **kwargs: Any) -> ForagingEnv:
    """The foraging world as a PettingZoo ``ParallelEnv``."""
    return ForagingEnv(render_mode=render_mode, **kwargs)


class ForagingAEC(parallel_to_aec_wrapper):
    """PettingZoo's ``parallel_to_aec_wrapper`` that forwards ``state_space`` live.

    The stock wrapper copies ``state_space`` once, when it is made; the parallel
    env's ``state_space`` follows ``max_cycles`` (the bounds of ``t`` and
    ``deposited``), so a copy would go stale when a test or trainer sets
    ``max_cycles``. ``state()`` is forwarded by the stock wrapper.
    """

    @property
    def state_space(self) -> Box:
        return self.env.state_space


def env(render_mode: str | None = None, **kwargs: Any) -> AECEnv:
    """The foraging world as a PettingZoo ``AECEnv``: what ``parallel_to_aec`` makes
    (the ``OrderEnforcingWrapper`` around the conversion), with the conversion's
    ``state_space`` forwarded live (:class:`ForagingAEC`)."""
    return OrderEnforcingWrapper(
        ForagingAEC(parallel_env(render_mode=render_mode, **kwargs))
    )
