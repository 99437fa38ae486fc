"""One factory that turns a behavior or a controller into something that runs it on
a world's agents: a :class:`~hfa_marl.groups.Group` for an ordinary behavior, a
:class:`~hfa_marl.controllers.TeamRunner` for a controller.

What decides is the behavior's own definition, never a first attempt that failed: a
behavior whose atomic behaviors are all actions of the world is ordinary; one that
performs names the world does not have is a controller when every such name is a
command of the world (a library behavior, possibly with bindings:
``go-to__A__station``), and otherwise an error naming them. So a typo in a plain
behavior's binding is reported as what it is. The CLI, batch evaluation and the
interactive trainer all build their runners here.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Protocol, runtime_checkable

import numpy as np

from hfa_marl.controllers import Team, TeamRunner, parse_command
from hfa_marl.errors import GroundingError, ValidationError
from hfa_marl.grounding import World, schema_of
from hfa_marl.groups import Group, resolve_behavior
from hfa_marl.model import DONE_BEHAVIOR, HFA, IDLE

__all__ = ["AgentRunner", "commands_of", "is_controller", "runner_for", "team_rows"]


@runtime_checkable
class AgentRunner(Protocol):
    """What runs a behavior on some of a world's agents, one tick at a time."""

    @property
    def indices(self) -> np.ndarray:
        """The rows of the world whose actions :meth:`act_array` returns."""
        ...

    def reset(self, seed: int | None = None) -> None: ...

    def act_array(self, obs: np.ndarray) -> np.ndarray: ...


def commands_of(hfa: HFA, world: object) -> list[str]:
    """The atomic behaviors of ``hfa`` that are not actions of ``world``: the
    commands it gives, if it is a controller (empty for an ordinary behavior)."""
    _, actions = schema_of(world)
    return sorted(hfa.atomic_behaviors() - set(actions) - {IDLE, DONE_BEHAVIOR})


def is_controller(
    hfa: HFA, world: object, library: Mapping[str, HFA] | None = None
) -> bool:
    """Whether ``hfa`` commands teams of ``world``'s agents rather than acting
    itself. Raises :class:`GroundingError` when it performs names that are neither
    actions of the world nor commands of ``library`` behaviors."""
    names = commands_of(hfa, world)
    if not names:
        return False
    unknown = []
    for name in names:
        try:
            behavior, _ = parse_command(name)
        except ValidationError:
            unknown.append(name)
            continue
        if library is None or behavior not in library:
            unknown.append(name)
    if unknown:
        _, actions = schema_of(world)
        where = "no library was given" if library is None else \
            f"library behaviors: {sorted(library)}"
        raise GroundingError(
            f"{hfa.name}: performs {unknown}, which are neither actions of the world "
            f"({list(actions)}) nor commands naming library behaviors ({where})"
        )
    return True


def team_rows(n_agents: int, team_size: int | None) -> list[range]:
    """Consecutive teams of ``team_size`` agents (the last one smaller if it must);
    None: one team of all."""
    if team_size is None:
        return [range(n_agents)]
    if isinstance(team_size, bool) or not isinstance(team_size, int | np.integer) \
            or team_size < 1:
        raise ValidationError(f"team_size must be an int >= 1 or None; got "
                              f"{team_size!r}")
    return [range(a, min(a + int(team_size), n_agents))
            for a in range(0, n_agents, int(team_size))]


def runner_for(
    behavior: HFA | str,
    world: object,
    *,
    bind: Mapping[str, str] | None = None,
    library: Mapping[str, HFA] | None = None,
    team_size: int | None = None,
    agents: Sequence | None = None,
    stochastic: bool = True,
    vectorized: bool = True,
) -> Group | TeamRunner:
    """Run ``behavior`` (an HFA or a name in ``library``, default the shipped one)
    on the agents of ``world``: a :class:`Group` for an ordinary behavior (over
    ``agents``, default all), a :class:`TeamRunner` for a controller, its agents split
    into consecutive teams of ``team_size`` (None: one team of all), one controller
    each. ``team_size`` does nothing for an ordinary behavior. ``world`` may be a
    PettingZoo env (a controller's teams then run on its batched core,
    ``env.unwrapped.world``, and the runner's ``act`` takes and returns its dicts)."""
    lib = library
    hfa = resolve_behavior(behavior, lib)
    if lib is None and commands_of(hfa, world):
        from hfa_marl.library import load_library

        lib = load_library()
    if is_controller(hfa, world, lib):
        ids = None
        core = getattr(getattr(world, "unwrapped", world), "world", None)
        if not isinstance(getattr(world, "n_agents", None), int) and \
                isinstance(core, World):
            # a PettingZoo env: the team runs on its batched core, dicts by its ids
            ids = list(getattr(world, "possible_agents", range(core.n_agents)))
            world = core
        if agents is not None:
            raise ValidationError(
                f"{hfa.name} is a team controller: it runs on every agent of the "
                "world, in teams of team_size (agents= is for ordinary behaviors)"
            )
        n = getattr(world, "n_agents", None)
        if not isinstance(n, int):
            raise GroundingError(
                f"{type(world).__name__} does not say how many agents it has")
        team = Team.for_controller(hfa, world, lib, teams=team_rows(n, team_size),
                                   stochastic=stochastic)
        return TeamRunner(hfa, team, bind=bind, stochastic=stochastic,
                          vectorized=vectorized, library=lib, agent_ids=ids)
    return Group(hfa, world, agents=agents, bind=bind, stochastic=stochastic,
                 vectorized=vectorized, library=lib)
