"""Controller agents: HFAs that command a team of agents (the paper's "hierarchies of
agents, with certain agents in control of teams of other agents").

A controller is an ordinary HFA, trained, saved and run like any behavior. What makes
it a controller is the world it runs on: a :class:`Team`. A team *is* a world in the
sense of :class:`hfa_marl.grounding.World` (``columns``, ``column_kinds``,
``actions``, ``reset``, ``observe``, ``step``), one row per team, wrapping the world
its members act in, so everything that trains or runs an HFA on a world works on it
unchanged: ``TrainingSession.start(team, 0)``, the episode loop that demonstrates a
behavior, ``Group(controller, team)``, the reference
:class:`~hfa_marl.runtime.Runner` and the vectorized runtime.

**Features** (``Team.columns``) are aggregates over the team's members, computed with
numpy from the members' observation rows, one reduction per statistic for all
columns and teams at once:

- ``team-done-fraction``: the fraction of members whose current command behavior has
  raised its done flag (0 for atomic commands and before the first command);
- for every continuous member column ``c``: ``team-mean(c)``, ``team-min(c)``,
  ``team-max(c)`` and ``team-fraction(c)`` (the fraction of members with ``c > 0``);
  for every categorical column only ``team-fraction(c)``; toroidal columns (angles)
  are not aggregated. A member column that has a target slot, ``base(T)``, gives
  ``team-<stat>-base(T)``, e.g. ``team-min-distance-to(nearest-food)``: the slot stays
  a slot, so a controller may take parameters like any behavior
  (``team-mean-distance-to(A)``). All aggregates are continuous.

  Once numba is loaded (a team built a target) the done fractions and the
  aggregates are one compiled call per aggregated column
  (:func:`hfa_marl._team_kernels.aggregates`): numpy's operations in numpy's
  order, the same bits (a min or max over a NaN or a -0.0 goes back to numpy).

**Team targets**: what a team builds from what its members sense, offered to the
members' behaviors as ground targets. With a world that offers
:class:`hfa_marl.grounding.Spatial` (where its agents are, where each senses a
target, distances and bearings in its own conventions) a team builds ``team-food``:
of the patches with food its members currently see (their ``nearest-food``), the one
nearest to the team's centroid (the centroid, not the member who saw it, so that
every member converges on the same patch). A member's ``distance-to(team-food)`` and
``angle-to(team-food)`` are computed from its own position; ``team-sees-food`` is
1.0 when any member sees food. With no member seeing food the two read as
``nearest-food`` does with nothing in sight (the world's sentinel distance, angle 0)
and ``team-sees-food`` is 0; the controller's row has ``team-sees-food`` too. So a
command such as ``go-to__A__team-food`` recruits the whole team to what one member
found. A world without the protocol simply offers no team targets. A team over
teams with ``share=True`` passes its own targets down: a squad's ``team-food`` is
then its coordinator's (what any agent of the whole team sees), so targets compose.
The nearest patch per team is found by compiled loops
(:mod:`hfa_marl._team_kernels`, numba, imported the first time a team builds a
target; one call a tick, with no ``np.hypot`` when each team keeps a single
candidate), bit for bit the numpy formulas they replaced; they read the world's own
index of what each agent senses when it offers one (``target_positions(...,
indexed=True)``), rewrite a team's copy of its target for its agents only when
it changed, and ``relative`` writes the members' columns in place. What depends
only on the layout (which view columns are written in place, the view's dtype,
the members of each command in use) is worked out once, not every tick. The
members' rows are not copied into one table a tick: a member runtime reads the
world's columns where they are and the team-target columns beside them
(``VectorRuntime.step(obs, extra=...)``); only when it cannot (few members, rows
not column-major) are the columns it reads copied into the view
(:meth:`Team._member_view` is the reference).

**Atomic behaviors** (``Team.actions``) are *commands*: "run behavior X with bindings
Y on every member". A command is a library behavior of the member world with its
parameters bound to ground targets, or an atomic action of the member world itself.
Its name is the whole definition, so a controller saved as ordinary JSON (its states
are atomic: ``{"atomic": "harvest"}``) recovers its command table when loaded
(:meth:`Team.for_controller`):

- ``harvest``: the member world's action ``harvest`` if it has one, else the library
  behavior ``harvest`` (which must have no parameters);
- ``go-to__A__station``: the library behavior ``go-to`` with ``A=station``; more
  bindings append more ``__P__target`` pairs, in the behavior's parameter order.
  (State names may only use ``[A-Za-z0-9_-]``, so ``go-to@A=station`` is not a name;
  behavior, parameter and target names may not contain ``__``.)

``idle`` is always among the actions and means **keep the current command**: the
controller's start and done states (one tick each) are its own bookkeeping and do not
stall the team. Before the first command the members idle. To make a team stand
still, give it a command of the member world's atomic ``idle`` under another name,
e.g. ``Command("rest", "idle")``.

**A command is issued** when a team's controller action switches to it from any other
action (``idle`` included), as a parent HFA resets a child it enters: the members of
that team are restarted in bulk in that command's runtime (state ``start``, done
flags cleared, fresh random streams), so ``team-done-fraction`` starts at 0, and their
first tick is ``start`` (idle). While the command stays, members keep running it; a
member whose command behavior raised done goes on as a root HFA does (done, start,
...) and its done flag stays raised until the next issue, as a child's does while its
parent stays in the state. There is one :class:`~hfa_marl.vectorized.VectorRuntime`
per command over all the team's members; each tick every command in use advances its
members in one pass.

**One tick** (:class:`TeamRunner`, which runs the controllers beside other runners
on the bottom world): ``rows = team.sense(obs)`` (aggregates of the world as the last
action left it, done flags as the members' last tick left them), the controllers
decide and perform on ``rows`` (their transition sees the members' done fraction of
the same tick, as a parent sees its child's done flag), then
``team.command(commands)`` issues changed commands and advances the members,
returning one atomic action per member. ``sense`` must precede each ``command``.
As a World, ``team.step(commands)`` does the same and steps the bottom world (its
other agents idle), returning the teams' rows, rewards (the sum of each team's) and
flags.

**Controllers of controllers** follow by construction: a team's member world may
itself be a :class:`Team`. Its members are then the lower teams (its rows), its
aggregates are over their aggregate rows (``team-mean-team-mean(food-stored-in-me)``,
or ``team-done-fraction``: the fraction of lower controllers that raised done), and
its commands are controller behaviors of the lower team world (``forage-team``) or
the lower team's own commands (``deposit``: every lower team is commanded to deposit).
``sense`` and ``command`` take and return the *bottom* world's arrays, passing
through every level, so a :class:`TeamRunner` drives any depth of hierarchy.

Recording caveat: ``TrainingSession`` records the default example ``<S_j, f, S_j>``
with the features ``f`` read before the switch, so the ``team-done-fraction`` it
holds is the old command's (the core corrects this only for the implicit ``done``
feature). Coaches that use the done fraction should expect their entered state's
default examples to carry it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import ModuleType

import numpy as np

from hfa_marl.errors import GroundingError, HFAError, ValidationError
from hfa_marl.features import FeatureKind, format_feature, is_valid_name, parse_feature
from hfa_marl.grounding import Spatial, schema_of, top_binding
from hfa_marl.groups import Group
from hfa_marl.model import DONE_BEHAVIOR, HFA, IDLE, START, State
from hfa_marl.rng import agent_keys
from hfa_marl.vectorized import VectorRuntime

__all__ = [
    "DONE_FRACTION",
    "SEP",
    "STATS",
    "TEAM_TARGETS",
    "Command",
    "Team",
    "TeamRunner",
    "aggregate_name",
    "command_name",
    "controller_commands",
    "parse_command",
    "resolve_command",
    "sees_column",
]

#: Separator of a command name's parts: ``go-to__A__station``.
SEP = "__"
#: The aggregate column of done flags.
DONE_FRACTION = "team-done-fraction"
#: Statistics of continuous member columns (categorical ones get ``fraction`` only).
STATS = ("mean", "min", "max", "fraction")
_RESERVED = (IDLE, DONE_BEHAVIOR, START)
_CON = FeatureKind.CONTINUOUS.value
_CAT = FeatureKind.CATEGORICAL.value
_TOR = FeatureKind.TOROIDAL.value
#: The ground target a member senses food by.
SENSED_FOOD = "nearest-food"
#: The team targets a team builds by default (when its world is Spatial): name ->
#: the ground target each member senses it from.
TEAM_TARGETS = {"team-food": SENSED_FOOD}


_FLOATS = (np.dtype(np.float32), np.dtype(np.float64))
_compiled: ModuleType | None = None


def _kernels() -> ModuleType:
    """The team target's compiled loops, loaded (and numba imported) on first use."""
    global _compiled
    if _compiled is None:
        from hfa_marl import _team_kernels as k

        _compiled = k
    return _compiled


def _takes(method: object, keyword: str) -> bool:
    """Whether a (world's) method accepts ``keyword``: the optional, faster forms of
    the Spatial protocol (``target_positions(indexed=)``, ``relative(out=)``)."""
    key = (getattr(method, "__func__", method), keyword)
    got = _TAKES.get(key)
    if got is None:
        import inspect

        try:
            got = keyword in inspect.signature(method).parameters  # type: ignore
        except (TypeError, ValueError):
            got = False
        _TAKES[key] = got
    return got


_TAKES: dict[tuple[object, str], bool] = {}
#: ``done`` of the compiled aggregates once the done fractions are written
_NO_FLAGS = np.zeros(0, dtype=np.bool_)
#: ``which`` of a world that gives one position per agent (no index)
_NO_INDEX = np.zeros(0, dtype=np.intp)


def _gather(table: np.ndarray, which: np.ndarray, ok: np.ndarray) -> np.ndarray:
    """(n, 2) positions ``table[which]`` where ``ok``, zero elsewhere (as
    ``target_positions`` gives them)."""
    pos = np.zeros((len(which), 2), dtype=table.dtype)
    pos[ok] = table[which[ok]]
    return pos


def sees_column(target: str) -> str:
    """``team-sees-food`` for ``team-food``: whether any member sees one."""
    return "team-sees-" + target.removeprefix("team-")


# ------------------------------------------------------------------------ commands


@dataclass(frozen=True, eq=False)
class Command(State):
    """One atomic behavior of a controller: run ``behavior`` (a library HFA of the
    member world with ``bindings``, or one of its atomic action names) on the team.

    A command is a state of the team's world: a name, a behavior and bindings; it
    adds the checks that make it a valid command."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if not is_valid_name(self.name) or self.name in _RESERVED:
            raise ValidationError(
                f"command name {self.name!r} is not a valid name or is reserved "
                f"({', '.join(_RESERVED)})"
            )
        if isinstance(self.behavior, HFA):
            top_binding(self.behavior, self.bindings)
        elif not isinstance(self.behavior, str):
            raise ValidationError(f"command {self.name!r}: behavior must be an HFA or "
                                  "an atomic action name")
        elif self.bindings:
            raise ValidationError(
                f"command {self.name!r}: atomic action {self.behavior!r} takes no "
                "bindings"
            )


def command_name(behavior: HFA | str, bindings: Mapping[str, str] | None = None) -> str:
    """The conventional name of a command: ``harvest``, ``go-to__A__station``.

    Bindings go in the behavior's parameter order (sorted by parameter when
    ``behavior`` is only a name), so one command has one name.
    """
    bindings = dict(bindings or {})
    name = behavior.name if isinstance(behavior, HFA) else behavior
    order = list(behavior.parameters) if isinstance(behavior, HFA) else sorted(bindings)
    parts = [name]
    for p in order:
        if p in bindings:
            parts += [p, bindings[p]]
    for part in parts:
        if not is_valid_name(part) or SEP in part:
            raise ValidationError(
                f"command part {part!r} is not a name without {SEP!r}; cannot name "
                f"the command {name}{bindings}"
            )
    return SEP.join(parts)


def parse_command(name: str) -> tuple[str, dict[str, str]]:
    """``'go-to__A__station'`` -> ``('go-to', {'A': 'station'})``."""
    if not is_valid_name(name):
        raise ValidationError(f"command name {name!r} is not a valid name")
    parts = name.split(SEP)
    if len(parts) % 2 == 0 or any(not p for p in parts):
        raise ValidationError(
            f"command name {name!r}: expected 'behavior' or "
            f"'behavior{SEP}P{SEP}target[{SEP}Q{SEP}target...]'"
        )
    rest = parts[1:]
    return parts[0], dict(zip(rest[::2], rest[1::2], strict=True))


def resolve_command(
    spec: str | Command | HFA | tuple[str, Mapping[str, str]],
    member_actions: Sequence[str],
    library: Mapping[str, HFA] | None = None,
) -> Command:
    """A :class:`Command` from its name (the convention above), an HFA without
    parameters, or a ``(behavior, bindings)`` pair. A name without bindings that is
    an atomic action of the member world is that action (what the world does itself
    comes first); otherwise it is looked up in ``library``."""
    if isinstance(spec, Command):
        return spec
    if isinstance(spec, HFA):
        return Command(command_name(spec), spec)
    if isinstance(spec, tuple) and len(spec) == 2:
        behavior, bindings = str(spec[0]), dict(spec[1])
        if not bindings and behavior in member_actions:
            return Command(behavior, behavior)
        hfa = _look_up(behavior, library, member_actions)
        return Command(command_name(hfa, bindings), hfa, bindings)
    if not isinstance(spec, str):
        raise ValidationError(
            f"command {spec!r}: expected a name, a Command, an HFA or "
            "(behavior, bindings)"
        )
    behavior, bindings = parse_command(spec)
    if not bindings and behavior in member_actions:
        return Command(spec, behavior)
    hfa = _look_up(behavior, library, member_actions)
    return Command(spec, hfa, bindings)


def _look_up(
    behavior: str, library: Mapping[str, HFA] | None, member_actions: Sequence[str]
) -> HFA:
    if library is not None and behavior in library:
        return library[behavior]
    raise GroundingError(
        f"command behavior {behavior!r} is neither an action of the member world "
        f"({list(member_actions)}) nor a library behavior"
        + ("" if library is None else f" ({sorted(library)})")
    )


def controller_commands(
    controller: HFA, member_world: object, library: Mapping[str, HFA] | None = None
) -> tuple[Command, ...]:
    """The command table of a (loaded) controller: its atomic behaviors other than
    ``idle``, resolved by name against the member world and ``library``, sorted."""
    _, actions = schema_of(member_world)
    names = sorted(controller.atomic_behaviors() - {IDLE})
    if not names:
        raise ValidationError(f"{controller.name}: has no commands (atomic behaviors)")
    return tuple(resolve_command(n, actions, library) for n in names)


def aggregate_name(stat: str, column: str) -> str:
    """``team-mean(food-stored-in-me)``; ``team-min-distance-to(nearest-food)`` for
    a column with target slots (the slots stay slots)."""
    base, args = parse_feature(column)
    if args:
        return format_feature(f"team-{stat}-{base}", args)
    return f"team-{stat}({column})"


# ---------------------------------------------------------------------------- team


def _row_count(world: object) -> int:
    n = getattr(world, "n_agents", None)
    if isinstance(n, int | np.integer):
        return int(n)
    raise GroundingError(
        f"{type(world).__name__} does not say how many agents (rows) it has "
        "(no int n_agents)"
    )


def _restart(rt: VectorRuntime, who: np.ndarray, keys: np.ndarray) -> None:
    """Reset the agents ``who`` of a runtime (start state, done flags cleared, tick
    0, new random keys), leaving the others as they are."""
    for st, dn in zip(rt.state, rt.done, strict=True):
        st[who] = 0
        dn[who] = False
    rt.ticks[who] = 0
    rt.keys[who] = keys


def _fill(buf: np.ndarray, sources: tuple[np.ndarray, list], copied: set[int],
          columns: Sequence[int] | None) -> None:
    """Copy ``columns`` (None: all) into the view ``buf`` but those ``copied``:
    ``sources`` is the members' rows (the first columns) and, per later column,
    ``(column, rows)`` (``rows``: None or the members' rows of a column of every
    bottom row), None if already there."""
    rows, extra = sources
    c = rows.shape[1]
    for j in range(c + len(extra)) if columns is None else columns:
        if j not in copied:
            if j < c:
                buf[:, j] = rows[:, j]
            elif (src := extra[j - c]) is not None:
                col, sel = src
                buf[:, j] = col if sel is None else col[sel]
            copied.add(j)


def _step(rt: VectorRuntime, rows: np.ndarray, who: np.ndarray | None,
          extra: np.ndarray | None) -> np.ndarray:
    """``rt.step`` of the members ``who`` (None: all), ``extra`` columns apart."""
    if extra is None:
        return rt.step(rows) if who is None else rt.step(rows, who)
    return rt.step(rows, who, extra=extra)


class Team:
    """The world of controller agents: each row is one team of member agents of
    ``world``, each column an aggregate over a team's members, each action a command.

    ``world``: the member world (``columns``, ``actions``, optional ``column_kinds``
    and an int ``n_agents``), possibly another :class:`Team`. ``commands``: command
    names, :class:`Command` objects, HFAs or ``(behavior, bindings)`` pairs (see
    :func:`resolve_command`). ``teams``: the member rows of each team (disjoint,
    non-empty); default one team of every row. ``aggregate``: the member columns to
    aggregate (default all that are not toroidal); ``stats``: the statistics of
    continuous columns. ``targets``: team target -> the ground target members sense
    it by (default :data:`TEAM_TARGETS` when the bottom world is
    :class:`~hfa_marl.grounding.Spatial`, else none); ``share``: pass this team's
    targets down to the teams below (the member world must be a Team).
    """

    def __init__(
        self,
        world: object,
        commands: Sequence[str | Command | HFA | tuple[str, Mapping[str, str]]],
        *,
        teams: Sequence[Sequence[int]] | None = None,
        library: Mapping[str, HFA] | None = None,
        aggregate: Sequence[str] | None = None,
        stats: Sequence[str] = STATS,
        stochastic: bool = True,
        targets: Mapping[str, str] | None = None,
        share: bool = False,
    ):
        self.world = world
        self._bottom = self.bottom
        self.member_columns, self.member_actions = schema_of(world)
        n_rows = _row_count(world)
        self._init_teams(teams, n_rows)
        self._init_targets(targets, share)
        self._init_commands(commands, library, stochastic)
        self._init_columns(world, aggregate, stats)
        #: the team of each agent in :attr:`agents` (-1: an agent of the bottom world
        #: that a lower team holds but none of ours does)
        self._agent_team = self._teams_of_agents()
        self._init_index()
        self.reset_members()

    # -- construction -------------------------------------------------------------

    @classmethod
    def for_controller(
        cls, controller: HFA, world: object, library: Mapping[str, HFA] | None = None,
        **kwargs: object,
    ) -> Team:
        """The team world a (loaded) controller runs on: its commands recovered from
        its atomic behaviors' names (:func:`controller_commands`)."""
        return cls(world, controller_commands(controller, world, library),
                   library=library, **kwargs)  # type: ignore[arg-type]

    def _init_teams(self, teams: Sequence[Sequence[int]] | None, n_rows: int) -> None:
        if teams is None:
            teams = [range(n_rows)]
        groups = [np.asarray(list(t), dtype=np.intp) for t in teams]
        if not groups or any(len(g) == 0 for g in groups):
            raise ValidationError("a Team needs at least one team, each non-empty")
        members = np.concatenate(groups)
        if len(np.unique(members)) != len(members):
            raise ValidationError("teams must not share members")
        bad = members[(members < 0) | (members >= n_rows)]
        if len(bad):
            raise ValidationError(
                f"member row {int(bad[0])} is out of range for a world of {n_rows} "
                "agents"
            )
        #: the member rows (of the member world), team by team
        self.members = members
        #: the team of each member (aligned with ``members``)
        self.team_of = np.repeat(np.arange(len(groups)), [len(g) for g in groups])
        self.sizes = np.array([len(g) for g in groups], dtype=np.int64)
        self.n_teams = len(groups)
        self._starts = np.concatenate([[0], np.cumsum(self.sizes)[:-1]]).astype(np.intp)
        self._all_rows = len(members) == n_rows and bool(
            np.array_equal(members, np.arange(n_rows)))

    def _init_targets(self, targets: Mapping[str, str] | None, share: bool) -> None:
        """Team targets: what the team builds from what its members sense."""
        bottom = self.bottom
        spatial = isinstance(bottom, Spatial)
        if targets is None:
            has_food = f"distance-to({SENSED_FOOD})" in schema_of(bottom)[0]
            targets = dict(TEAM_TARGETS) if spatial and has_food else {}
        elif targets and not spatial:
            raise GroundingError(
                f"team targets {sorted(targets)}: the world {type(bottom).__name__} "
                "offers no positions of what its agents sense (grounding.Spatial)")
        for name in targets:
            if not is_valid_name(name) or not name.startswith("team-") or SEP in name:
                raise ValidationError(
                    f"team target {name!r}: a name starting with 'team-'")
        #: team target -> the ground target each member senses it from
        self.targets: dict[str, str] = dict(targets)
        self.share = bool(share)
        if share and not isinstance(self.world, Team):
            raise ValidationError("share=True passes team targets down to lower "
                                  "teams: the member world must be a Team")
        # a lower team whose targets come from above uses those of the upper team
        self._shared: dict[str, tuple[np.ndarray, np.ndarray]] | None = None
        if share:
            lower = self.world
            missing = sorted(set(self.targets) - set(lower.targets))  # type: ignore
            if missing:
                raise ValidationError(
                    f"share=True: the lower teams build no {missing} to take from "
                    "above (give them the same targets)")
            lower._shared = {}  # type: ignore[union-attr]
        #: what the members' behaviors see: the member world's columns, then per
        #: team target its distance, angle and whether the team sees one
        extra, kinds = [], []
        if not isinstance(self.world, Team):
            for name in self.targets:
                extra += [f"distance-to({name})", f"angle-to({name})",
                          sees_column(name)]
                kinds += [_CON, _TOR, _CAT]
        self.view_columns = (*self.member_columns, *extra)
        self._extra_kinds = tuple(kinds)
        self._sees = np.zeros((self.n_teams, len(self.targets)), dtype=bool)

    def _init_commands(self, commands: Sequence, library: Mapping[str, HFA] | None,
                       stochastic: bool) -> None:
        specs = [c for c in commands if c != IDLE]
        cmds = tuple(resolve_command(c, self.member_actions, library) for c in specs)
        if not cmds:
            raise ValidationError("a Team needs at least one command besides idle")
        names = [c.name for c in cmds]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValidationError(f"duplicate commands {dup}")
        self.commands = cmds
        #: the controller's atomic behaviors: the commands, then ``idle`` (keep)
        self.actions: tuple[str, ...] = (*names, IDLE)
        self.idle = len(cmds)
        index = {a: i for i, a in enumerate(self.member_actions)}
        if IDLE not in index:
            raise GroundingError(
                f"the member world has no {IDLE!r} action; its actions: "
                f"{list(self.member_actions)}"
            )
        self._member_idle = index[IDLE]
        self._atomic = np.full(len(cmds), -1, dtype=np.int64)
        self._runtimes: list[VectorRuntime | None] = []
        for k, c in enumerate(cmds):
            if isinstance(c.behavior, HFA):
                self._runtimes.append(VectorRuntime(
                    c.behavior, (self.view_columns, self.member_actions),
                    bind=c.bindings, stochastic=stochastic))
            else:
                if c.behavior not in index:
                    raise GroundingError(
                        f"command {c.name!r}: {c.behavior!r} is not an action of the "
                        f"member world; its actions: {list(self.member_actions)}"
                    )
                self._atomic[k] = index[c.behavior]
                self._runtimes.append(None)

    def _init_columns(self, world: object, aggregate: Sequence[str] | None,
                      stats: Sequence[str]) -> None:
        unknown = [s for s in stats if s not in STATS]
        if unknown:
            raise ValidationError(f"unknown statistics {unknown}; known: {list(STATS)}")
        kinds = tuple(getattr(world, "column_kinds", ()) or ())
        if len(kinds) != len(self.member_columns):
            kinds = (_CON,) * len(self.member_columns)
        index = {c: i for i, c in enumerate(self.member_columns)}
        if aggregate is None:
            aggregate = [c for c, k in zip(self.member_columns, kinds, strict=True)
                         if k != FeatureKind.TOROIDAL.value]
        missing = [c for c in aggregate if c not in index]
        if missing:
            raise GroundingError(
                f"cannot aggregate {missing}: not columns of the member world; its "
                f"columns: {list(self.member_columns)}"
            )
        names, stat_of, col_of = [DONE_FRACTION], [], []
        for c in aggregate:
            j = index[c]
            if kinds[j] == FeatureKind.TOROIDAL.value:
                raise ValidationError(f"cannot aggregate the toroidal column {c!r}")
            for s in (stats if kinds[j] == _CON else ("fraction",)):
                if s in stats:
                    names.append(aggregate_name(s, c))
                    stat_of.append(STATS.index(s))
                    col_of.append(j)
        n_aggregates = len(names)
        names += [sees_column(t) for t in self.targets]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValidationError(f"aggregate columns clash: {dup}")
        self.columns: tuple[str, ...] = tuple(names)
        self.column_kinds: tuple[str, ...] = (
            (_CON,) * n_aggregates + (_CAT,) * len(self.targets))
        self.column_index: Mapping[str, int] = {c: i for i, c in enumerate(names)}
        used = sorted(set(col_of))
        pos = {c: i for i, c in enumerate(used)}
        self._used = np.asarray(used, dtype=np.intp)
        self._stat_of = np.asarray(stat_of, dtype=np.intp)
        self._col_pos = np.asarray([pos[c] for c in col_of], dtype=np.intp)
        self._stats_needed = sorted(set(stat_of))
        #: (statistic, position in ``_used``) of each aggregate, grouped by column
        self._used_list = [int(c) for c in used]
        self._pairs = [(s, pos[c])
                       for s, c in zip(stat_of, col_of, strict=True)]
        #: per aggregated member column, its statistics and their columns of the
        #: teams' rows (the compiled pass, a column at a time; the done fraction
        #: with the first, or alone when nothing is aggregated)
        per: dict[int, tuple[list[int], list[int]]] = {}
        for i, (st, c) in enumerate(zip(stat_of, col_of, strict=True)):
            got = per.setdefault(c, ([], []))
            got[0].append(st)
            got[1].append(1 + i)
        self._agg_plan = [(c, np.asarray(st, dtype=np.intp),
                           np.asarray(at, dtype=np.intp))
                          for c, (st, at) in per.items()] or [
            (-1, np.zeros(0, np.intp), np.zeros(0, np.intp))]

    def _init_index(self) -> None:
        """Index arrays a tick would otherwise re-derive, made once: our agents of
        the bottom world (``_ta``) and their teams (``_tt``), each team's agent
        count, a stable order of ``_ta`` by team (None: already in team order) and
        whether ``_ta`` is every bottom row in order (then nothing is gathered)."""
        team = self._agent_team
        mine = team >= 0
        self._ta = np.asarray(self.agents, dtype=np.intp)[mine]
        self._tt = np.asarray(team[mine], dtype=np.intp)
        self._tcount = np.bincount(self._tt, minlength=self.n_teams).astype(np.float64)
        order = np.argsort(self._tt, kind="stable")
        self._torder = None if np.array_equal(order, np.arange(len(order))) else order
        #: the kernels' visiting order: team ``g``'s agents are
        #: ``_ta[_korder[_kstarts[g]:_kstarts[g] + _kcount[g]]]``, in order
        self._korder = order.astype(np.intp)
        self._kcount = np.bincount(self._tt, minlength=self.n_teams).astype(np.intp)
        self._kstarts = np.concatenate(
            [[0], np.cumsum(self._kcount)[:-1]]).astype(np.intp)
        #: where each team's run of ``_ta`` starts (when they are in team order)
        self._tstarts = np.concatenate(
            [[0], np.cumsum(self._tcount[:-1])]).astype(np.intp)
        self._tmax = int(self._tcount.max()) if self.n_teams else 0
        #: the first of each team's agents (a row of the bottom world)
        first = np.zeros(self.n_teams, dtype=np.intp)
        teams, at = np.unique(self._tt, return_index=True)
        first[teams] = self._ta[at]
        self._tfirst = first
        #: teams are consecutive non-empty runs of ``_ta`` (``reduceat`` applies)
        self._truns = self._torder is None and bool((self._tcount > 0).all())
        n = getattr(self.bottom, "n_agents", None)
        self._tall = isinstance(n, int | np.integer) and len(self._ta) == n and bool(
            np.array_equal(self._ta, np.arange(n)))
        #: per team target, what each bottom agent sees of it: (distance, angle,
        #: valid), set by the targets pass of a tick
        self._target_cols: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        self._view: np.ndarray | None = None  # the members' rows, reused a tick
        #: what each set of commands in use reads (see _reads_of)
        self._reads: dict[tuple[int, ...], tuple] = {}
        #: the view and its columns ``relative`` wrote this tick (no copy needed)
        self._in_place: tuple[np.ndarray | None, frozenset[int]] = (None, frozenset())
        #: what a tick would otherwise re-derive from the layout of its arrays
        #: (the view's columns written in place, its dtype): key -> plan, each
        #: plan valid while its view is ``_view``
        self._plans: dict[tuple, tuple] = {}
        self._col_dtypes: tuple[np.dtype, ...] = ()
        #: the kernels' buffers per sensed target, kept across ticks (fresh ones
        #: cost page faults); what they return (a target's positions for every
        #: agent) depends on the sensed target only, so two team targets of one
        #: sensed target may share them
        self._scratch: dict[str, tuple[np.ndarray, ...]] = {}
        #: whether a world's class offers ``target_positions(indexed=True)`` (the
        #: bottom world's, or a stand-in's the tests pass)
        self._indexed: dict[type, bool] = {}
        #: the kernels may skip ``_ta`` and ``_korder`` (both the identity)
        self._direct = self._tall and self._torder is None
        #: what sense reads every tick, looked up once
        self._lower = isinstance(self.world, Team)
        self._agg_end = len(self.columns) - len(self.targets)
        self._target_list = list(enumerate(self.targets.items()))

    def _teams_of_agents(self) -> np.ndarray:
        if not isinstance(self.world, Team):
            return self.team_of
        of_row = np.full(self.world.n_teams, -1, dtype=np.intp)
        of_row[self.members] = self.team_of
        lower = self.world._agent_team
        return np.where(lower >= 0, of_row[np.maximum(lower, 0)], -1)

    @property
    def _rows(self) -> np.ndarray | None:
        """What the members' runtimes step on this tick (set by :meth:`sense`,
        None once :meth:`command` took it): the members' rows, with the team-target
        columns if any. Read from outside, the whole view; :meth:`command` copies
        only the columns its runtimes read (:meth:`_fill`)."""
        if self._lazy is not None:
            self._fill(None)
        return self._sensed

    @_rows.setter
    def _rows(self, rows: np.ndarray | None) -> None:
        self._sensed = rows
        self._lazy: tuple | None = None  # the view's sources, not yet copied
        self._copied: set[int] = set()

    # -- world protocol -------------------------------------------------------------

    @property
    def n_agents(self) -> int:
        """Rows of this world: one per team (what a Group of controllers runs on)."""
        return self.n_teams

    @property
    def agents(self) -> np.ndarray:
        """Rows of the *bottom* world that :meth:`step`'s actions are for."""
        return self.world.agents if isinstance(self.world, Team) else self.members

    @property
    def bottom(self) -> object:
        """The world at the bottom of the team hierarchy (whose agents act)."""
        return self.world.bottom if isinstance(self.world, Team) else self.world

    def __repr__(self) -> str:
        return (f"<Team: {self.n_teams} team(s) of {self.sizes.tolist()} members; "
                f"commands {[c.name for c in self.commands]}>")

    # -- running --------------------------------------------------------------------

    def reset_members(self, seed: int | np.random.Generator | None = None) -> None:
        """No command yet (members idle); ``seed`` fixes the members' random streams
        (each issue draws fresh ones from it). The world is left as it is."""
        self._rng = np.random.default_rng(seed)
        m = len(self.members)
        for rt in self._runtimes:
            if rt is not None:
                rt.reset(agent_keys(self._rng, m))
        #: the command each team runs (index into ``commands``), -1 before the first
        self.current = np.full(self.n_teams, -1, dtype=np.int64)
        self._in_use = [-1]  # np.unique(current): changes only when one is issued
        self._who: tuple[list[int], list] | None = None  # see _who_of
        self._reads_now: tuple[list[int], tuple] | None = None  # _reads_of(used)
        #: how many times each team has been issued each command
        self.issued = np.zeros((self.n_teams, len(self.commands)), dtype=np.int64)
        self._last = np.full(self.n_teams, self.idle, dtype=np.int64)
        self._rows = None
        if isinstance(self.world, Team):
            self.world.reset_members(self._rng)

    # -- the World protocol: the team's rows, stepping the bottom world -----------

    def reset(self, seed: int | None = None) -> np.ndarray:
        """Reset the bottom world and the members (from ``seed``); the teams' first
        rows."""
        obs = self.bottom.reset(seed)
        self.reset_members(seed)
        return self.sense(obs)

    def observe(self) -> np.ndarray:
        """The teams' rows for the bottom world's current state."""
        return self.sense(self.bottom.observe())

    def step(
        self, commands: Sequence[int] | np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """One tick of the whole hierarchy: the members act on ``commands`` (one per
        team, indices into :attr:`actions`), the bottom world's other agents idle.
        Returns the teams' rows, each team's reward (the sum of its agents'), and
        whether all of a team's agents terminated / truncated."""
        bottom = self.bottom
        if self._sensed is None:
            self.sense(bottom.observe())
        actions = np.full(bottom.n_agents, bottom.actions.index(IDLE), dtype=np.int64)
        actions[self.agents] = self.command(commands)
        obs, rewards, terms, truncs = bottom.step(actions)
        who, t = self._ta, self._tt
        n = np.bincount(t, minlength=self.n_teams)
        reward = np.bincount(t, weights=np.asarray(rewards, np.float64)[who],
                             minlength=self.n_teams)
        term = np.bincount(t, weights=np.asarray(terms)[who], minlength=self.n_teams)
        trunc = np.bincount(t, weights=np.asarray(truncs)[who],
                            minlength=self.n_teams)
        return (self.sense(obs), reward.astype(np.float32), term == n, trunc == n)

    def member_done(self) -> np.ndarray:
        """(members,) bool: whose current command behavior has raised done."""
        out = np.zeros(len(self.members), dtype=bool)
        used = self._in_use
        if len(used) == 1:  # one command for all (the usual case): no masks
            rt = self._runtimes[used[0]] if used[0] >= 0 else None
            if rt is not None:
                out[:] = rt.done[0]
            return out
        for k, who in self._who_of() or ():
            rt = self._runtimes[k]
            if rt is not None:
                out[who] = rt.done[0][who]
        return out

    def member_rows(self, obs: np.ndarray) -> np.ndarray:
        """The members' observation rows (of the member world) from the bottom
        world's observations; a lower Team observes here."""
        if isinstance(self.world, Team):
            rows = self.world.sense(obs)
        else:
            rows = np.asarray(obs)
        return rows if self._all_rows else rows[self.members]

    def sense(self, obs: np.ndarray) -> np.ndarray:
        """(n_teams, len(columns)) float64 aggregates, from the bottom world's
        observations (the world as the last action left it). Call once a tick,
        before :meth:`command`."""
        if self.targets:  # before a lower team senses: it may share them
            self._compute_targets(obs)
        if self._lower:  # member_rows: the lower teams' rows
            rows = self.world.sense(obs)  # type: ignore[union-attr]
            if not self._all_rows:
                rows = rows[self.members]
        elif self._all_rows and type(obs) is np.ndarray:
            rows = obs  # member_rows: every row of the bottom world, in order
        else:
            rows = self.member_rows(obs)
        if rows.ndim != 2 or rows.shape[1] != len(self.member_columns):
            raise ValueError(
                f"member observations must have {len(self.member_columns)} columns, "
                f"got shape {rows.shape}"
            )
        self._sensed, self._lazy = rows, None
        out = np.empty((self.n_teams, len(self.columns)))
        used = self._in_use
        if len(used) == 1:  # one command for every member (the usual case)
            rt = self._runtimes[used[0]] if used[0] >= 0 else None
            done = rt.done[0] if rt is not None else self.member_done()
        else:
            done = self.member_done()
        end = self._agg_end
        kern = _compiled
        if kern is not None and done.dtype == np.bool_ and rows.dtype in _FLOATS:
            # compiled once numba is loaded: the done fractions and the aggregates,
            # a call per column, numpy's operations in numpy's order (counts of
            # 0/1 are exact in any order: integer sums, then the division)
            starts, sizes = self._starts, self.sizes
            for c, stats, at in self._agg_plan:
                x = rows[:, c] if c >= 0 else done  # done: no column, any array
                if not kern.aggregates(x, stats, at, starts, sizes, out, done):
                    self._aggregates(rows, out[:, 1:end])
                    break
                done = _NO_FLAGS  # counted once
        else:
            np.divide(np.add.reduceat(done, self._starts, dtype=np.intp),
                      self.sizes, out=out[:, 0])
            if len(self._used):
                self._aggregates(rows, out[:, 1:end])
        if end < out.shape[1]:
            out[:, end:] = self._sees
        if self._target_cols:  # the members see the team targets too
            self._stage_view(rows)
        return out

    def _aggregates(self, rows: np.ndarray, out: np.ndarray | None = None
                    ) -> np.ndarray:
        """(n_teams, aggregates) of the members' rows: :meth:`_aggregates_reference`
        one column at a time (a float64 copy of each column read, one 1-D
        ``reduceat`` per statistic: the same sums as the 2-D reduction, without
        its gathers and the (stats, teams, columns) table). ``out``: where to
        write them (a slice of the teams' rows)."""
        starts, sizes = self._starts, self.sizes
        if out is None:
            out = np.empty((self.n_teams, len(self._stat_of)))
        x = pos = None
        for i, (s, p) in enumerate(self._pairs):
            if p != pos:
                pos = p
                x = rows[:, self._used_list[p]].astype(np.float64)
            if s == 0:  # mean
                np.divide(np.add.reduceat(x, starts), sizes, out=out[:, i])
            elif s == 1:
                out[:, i] = np.minimum.reduceat(x, starts)
            elif s == 2:
                out[:, i] = np.maximum.reduceat(x, starts)
            else:
                np.divide(np.add.reduceat((x > 0).astype(np.float64), starts),
                          sizes, out=out[:, i])
        return out

    def _aggregates_reference(self, rows: np.ndarray) -> np.ndarray:
        """(n_teams, aggregates) of the members' rows, one reduction per statistic
        for all columns and teams."""
        x = rows[:, self._used].astype(np.float64)
        starts, sizes = self._starts, self.sizes[:, None]
        mats = np.empty((len(STATS), self.n_teams, x.shape[1]))
        for s in self._stats_needed:
            if STATS[s] == "mean":
                mats[s] = np.add.reduceat(x, starts, axis=0) / sizes
            elif STATS[s] == "min":
                mats[s] = np.minimum.reduceat(x, starts, axis=0)
            elif STATS[s] == "max":
                mats[s] = np.maximum.reduceat(x, starts, axis=0)
            else:
                mats[s] = np.add.reduceat((x > 0).astype(np.float64), starts,
                                          axis=0) / sizes
        return mats[self._stat_of, :, self._col_pos].T

    def _member_view(self, rows: np.ndarray) -> np.ndarray:
        """The members' rows followed by what they see of the team targets, written
        into one column-major buffer kept across ticks: no stacking, and the
        members' runtimes read its columns without copying them out again."""
        m, c = rows.shape
        shape = (m, c + 3 * len(self._target_cols))
        # the columns' own precision (float32 for the foraging world): the runtimes
        # compare float32 columns exactly as float64 ones (``_ceil32``)
        dtype = np.result_type(rows.dtype, np.float32,
                               *(col.dtype for cols in self._target_cols
                                 for col in cols[:2]))
        buf = self._view
        if buf is None or buf.shape != shape or buf.dtype != dtype:
            buf = self._view = np.empty(shape, dtype=dtype, order="F")
        buf[:, :c] = rows
        sel = None if self._all_rows else self.members
        j = c
        for cols in self._target_cols:
            for col in cols:
                buf[:, j] = col if sel is None else col[sel]
                j += 1
        return buf

    def _view_buffer(self, m: int, c: int, dtype: np.dtype) -> np.ndarray:
        """The members' view, (m, c + 3 per team target), column-major, kept."""
        shape = (m, c + 3 * len(self.targets))
        buf = self._view
        if buf is None or buf.shape != shape or buf.dtype != dtype:
            # zeros: columns no runtime reads keep what they hold, never garbage
            buf = self._view = np.zeros(shape, dtype=dtype, order="F")
        return buf

    def _stage_view(self, rows: np.ndarray) -> None:
        """:meth:`_member_view` (its reference), the copying left to when
        :meth:`command` knows which runtimes step (:meth:`_fill`: only the columns
        they read, a fraction of the view; copying all of it was most of its
        cost). Team-target columns ``relative`` wrote in place need no copy.
        What depends only on the layout (the view's dtype and buffer, which
        columns are in place) is worked out once per layout (``_plans``)."""
        m, c = rows.shape
        cols = self._target_cols
        key = ("stage", m, c, rows.dtype, self._col_dtypes)
        plan = self._plans.get(key)
        if plan is None or plan[0] is not self._view or (
                plan[2] is not self._in_place[0]):
            dtype = np.result_type(rows.dtype, np.float32, *self._col_dtypes)
            buf = self._view_buffer(m, c, dtype)
            in_place = self._in_place[1] if self._in_place[0] is buf else ()
            # per target column: read from its source (True) or written in place
            copy = tuple(j not in in_place for j in range(c, c + 3 * len(cols)))
            plan = self._plans[key] = (buf, copy, self._in_place[0])
        buf, copy, _ = plan
        sel = None if self._all_rows else self.members
        src: list[tuple[np.ndarray, np.ndarray | None] | None] = []
        i = 0
        for three in cols:
            for col in three:
                src.append((col, sel) if copy[i] else None)
                i += 1
        self._sensed = buf
        self._lazy = (rows, src)
        self._copied = set()

    def _fill(self, columns: Sequence[int] | None) -> None:
        """Copy the view's ``columns`` (None: all) into the staged view."""
        if self._lazy is not None and self._sensed is not None:
            _fill(self._sensed, self._lazy, self._copied, columns)
            if columns is None:
                self._lazy = None

    def _reads_of(self, used: Sequence[int]
                  ) -> tuple[list[int], list[VectorRuntime], list[int]]:
        """The view's columns the runtimes of commands ``used`` read, those
        runtimes, and the columns read past the member world's own."""
        key = tuple(used)
        got = self._reads.get(key)
        if got is None:
            runtimes = [rt for k in used if k >= 0
                        and (rt := self._runtimes[k]) is not None]
            need = sorted({j for rt in runtimes for j in rt.reads})
            c = len(self.member_columns)
            got = self._reads[key] = (need, runtimes, [j for j in need if j >= c])
        return got

    def _relative_outs(self, obs: np.ndarray
                       ) -> list[tuple[np.ndarray, np.ndarray]] | None:
        """Where ``relative`` may write each team target's distance and angle: the
        view's own columns, when the members are every bottom row in order and
        the view is float32 (None: it returns new arrays, copied later). Sets
        ``_in_place`` (the view and the columns written there). Worked out once
        per layout of ``obs`` and view."""
        key = ("out", obs.shape, obs.dtype)
        plan = self._plans.get(key)
        if plan is not None and plan[0] is self._view:
            self._in_place = plan[1]
            return plan[2]
        if not (self._all_rows and obs.dtype == np.float32 and obs.ndim == 2
                and _takes(self._bottom.relative, "out")):  # type: ignore
            self._in_place = (None, frozenset())
            return None
        m, c = obs.shape
        buf = self._view_buffer(m, c, np.dtype(np.float32))
        outs = [(buf[:, c + 3 * j], buf[:, c + 3 * j + 1])
                for j in range(len(self.targets))]
        self._in_place = (buf, frozenset(
            c + 3 * j + d for j in range(len(self.targets)) for d in (0, 1)))
        self._plans[key] = (buf, self._in_place, outs)
        return outs

    def _compute_targets(self, obs: np.ndarray) -> None:
        """Each team target of each team, and what each member sees of it."""
        if not self.targets:
            return
        bottom = self._bottom
        lowest = not self._lower
        outs = self._relative_outs(obs) if lowest else None
        cols = []
        dtypes: list[np.dtype] = []
        shared = self._shared
        for j, (name, sensed) in self._target_list:
            if shared is not None and name in shared:
                xy, valid = shared[name]
                # what the upper team built is the same for all its agents, and a
                # team of ours lies inside one upper team: one agent says it
                self._sees[:, j] = valid.take(self._tfirst)
            else:
                xy, valid, sees = self._team_target(bottom, sensed)  # type: ignore
                self._sees[:, j] = sees
            if self.share:
                self.world._shared[name] = (xy, valid)  # type: ignore[union-attr]
            if lowest:
                if outs is None:
                    dist, ang = bottom.relative(xy, valid)  # type: ignore
                else:
                    dist, ang = bottom.relative(xy, valid, out=outs[j])  # type: ignore
                cols.append((dist, ang, valid))
                dtypes += (dist.dtype, ang.dtype)
        self._target_cols = cols
        self._col_dtypes = tuple(dtypes)

    def _team_target(self, bottom: Spatial, sensed: str
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Of the targets the team's agents sense, the one nearest to the team's
        centroid (ties: the agent first in :attr:`agents`): its position for every
        agent of the team (``xy``, (n, 2)), whether the team sees one (``valid`` per
        agent, ``sees`` per team). Compiled (:mod:`hfa_marl._team_kernels`: one
        pass over the agents per team, then one ``np.hypot`` of the few
        candidates that may be nearest), bit for bit :meth:`_team_target_numpy`,
        which it falls back to for positions that are not float or not finite."""
        indexed = self._indexed.get(type(bottom))
        if indexed is None:
            indexed = _takes(bottom.target_positions, "indexed")
            if "target_positions" not in getattr(bottom, "__dict__", ()):
                self._indexed[type(bottom)] = indexed  # a method of its class
        if indexed:
            # the world's own index of what each agent senses: no (n, 2) table
            table, which, ok = bottom.target_positions(  # type: ignore[call-arg]
                sensed, indexed=True)
        else:
            table, ok = bottom.target_positions(sensed)
            which = _NO_INDEX
        me = bottom.positions
        if type(table) is not np.ndarray or type(me) is not np.ndarray:
            table, me = np.asarray(table), np.asarray(me)
        if type(ok) is not np.ndarray or ok.dtype != np.bool_:
            ok = np.asarray(ok, dtype=bool)
        if type(which) is not np.ndarray or which.dtype != np.intp:
            which = np.asarray(which, dtype=np.intp)
        dtype = table.dtype
        plan = self._scratch.get(sensed)
        if plan is None or not (plan[0] is dtype and plan[1] is me.dtype
                                and plan[2] == me.shape and plan[3] > len(table)
                                and table.ndim == 2):
            plan = self._target_plan(bottom, sensed, table, me, plan)
        if plan is not None:
            args = plan[4]  # the index arrays and the buffers kept across ticks
            k = _compiled if _compiled is not None else _kernels()
            # the nearest per team and, when each team keeps one candidate (its
            # nearest without a distance), every agent's copy, in one call
            got, sees = k.target_indexed(table, which, ok, me, *args)
            if got == 0:
                return args[11], args[12], sees
            if got > 0:
                (ta, order, starts, count, direct, every, dx, dy, cand, team, _,
                 xy, valid, held, state) = args
                h = np.hypot(dx[:got], dy[:got])
                sees = k.spread_indexed(h, cand, team, got, table, which, ta, order,
                                        starts, count, len(xy), direct, every,
                                        xy, valid, held, state)
                return xy, valid, sees
        pos = table if not len(which) else _gather(table, which, ok)
        return self._team_target_numpy(bottom, sensed, pos, ok, me)

    def _target_plan(self, bottom: Spatial, sensed: str, table: np.ndarray,
                     me: np.ndarray, old: tuple | None) -> tuple | None:
        """What :meth:`_team_target` passes its kernel besides the world's arrays,
        for these arrays' dtypes and shapes: ``(table dtype, me dtype, me shape,
        rows the stamps hold, arguments)``, the buffers kept across ticks (fresh
        ones cost page faults) and made again only when a layout changes; None:
        positions the kernels do not take (the numpy path)."""
        dtype = table.dtype
        if not (dtype in _FLOATS and me.dtype in _FLOATS
                and table.ndim == me.ndim == 2):
            return None
        if old is not None:
            xy, stamp = old[4][11], old[4][10]
            if xy.dtype == dtype and len(xy) == len(me) and len(stamp) > len(table):
                # the same buffers (equal dtypes that are not the same object)
                plan = self._scratch[sensed] = (dtype, me.dtype, me.shape,
                                                len(stamp), old[4])
                return plan
        m, n = len(self._ta), int(bottom.n_agents)  # type: ignore[attr-defined]
        stamp = np.zeros(len(table) + 1, np.int64)
        args = (self._ta, self._korder, self._kstarts, self._kcount, self._direct,
                self._tall,
                # the kernels' scratch: offsets, candidates, their rows or teams
                np.empty(m), np.empty(m), np.empty(m, np.int64),
                np.empty(m, np.int64),
                # a counter, then per row of the table the tag of the team that
                # last counted it (near_indexed)
                stamp,
                # (n, 2) column-major: ``relative`` reads x and y as columns
                np.empty((2, n), dtype).T, np.empty(n, np.bool_),
                # what xy and valid hold per team (-1: nothing yet)
                np.zeros((self.n_teams, 2), dtype),
                np.full(self.n_teams, -1, np.int8))
        plan = self._scratch[sensed] = (dtype, me.dtype, me.shape, len(stamp), args)
        return plan

    def _team_target_numpy(
        self, bottom: Spatial, sensed: str, pos: np.ndarray | None = None,
        ok: np.ndarray | None = None, me: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`_team_target` with numpy (the reference of the compiled path, and
        its fallback): centroids by :meth:`_team_sums`, the nearest by a min per
        team over the sensing agents in team order (no sort a tick). ``pos``,
        ``ok``, ``me``: the sensed positions and the agents' own, if already read."""
        n = int(bottom.n_agents)  # type: ignore[attr-defined]
        a, t, nt, every = self._ta, self._tt, self.n_teams, self._tall
        if pos is None or ok is None:
            pos, ok = bottom.target_positions(sensed)
            pos, ok = np.asarray(pos), np.asarray(ok, dtype=bool)
        if me is None:
            me = np.asarray(bottom.positions)
        if not every:
            me = me.take(a, axis=0)
        centre = self._team_sums(me) / self._tcount[:, None]
        oka = ok if every else ok[a]
        order = self._torder  # candidates in team order, then in agents' order
        cand = np.flatnonzero(oka) if order is None else order[oka[order]]
        # positions as sensed (float32 stays float32: exact, and what relative uses)
        best = np.zeros((nt, 2), dtype=np.result_type(pos.dtype, np.float32))
        sees = np.zeros(nt, dtype=bool)
        if len(cand):
            tc = t[cand]
            p = pos.take(cand if every else a[cand], axis=0).astype(np.float64)
            off = p - centre.take(tc, axis=0)
            d = np.hypot(off[:, 0], off[:, 1])
            change = np.empty(len(tc), dtype=bool)  # where a team's run starts
            change[0] = True
            np.not_equal(tc[1:], tc[:-1], out=change[1:])
            seg = np.flatnonzero(change)
            if np.isfinite(d).all():
                dmin = np.minimum.reduceat(d, seg)
                hit = np.flatnonzero(d == dmin[np.cumsum(change) - 1])
                first = hit[np.searchsorted(hit, seg)]  # the first nearest a team
            else:  # NaN distances sort last, as a lexsort puts them
                by = np.lexsort((d, tc))
                first = by[np.r_[True, tc[by][1:] != tc[by][:-1]]]
            best[tc[first]] = p[first]
            sees[tc[first]] = True
        if every:  # column-major: ``relative`` reads x and y as columns
            xy = np.empty((n, 2), dtype=best.dtype, order="F")
            np.take(best[:, 0], t, out=xy[:, 0])
            np.take(best[:, 1], t, out=xy[:, 1])
            return xy, sees.take(t), sees
        xy = np.zeros((n, 2), dtype=best.dtype)
        valid = np.zeros(n, dtype=bool)
        xy[a] = best.take(t, axis=0)
        valid[a] = sees.take(t)
        return xy, valid, sees

    def _team_sums(self, v: np.ndarray) -> np.ndarray:
        """(n_teams, 2) float64 sums of the rows of ``v`` (one per agent of ``_ta``)
        by team, equal bit for bit to summing each team's rows in order from 0.0
        (``np.bincount`` with weights, the reference). One ``add.reduceat`` when the
        agents are in team order and the sum is exact whatever the order: float32
        values are multiples of ``2**(e - 23)`` for ``e`` the exponent of the
        smallest nonzero magnitude, so every partial sum of a team is exactly a
        float64 when ``team size * largest magnitude < 2**29 * smallest``
        (positions in an arena: always but within ~1e-3 of an axis). Otherwise,
        or for other dtypes, the sequential ``bincount``."""
        t, nt = self._tt, self.n_teams
        if self._truns and v.dtype == np.float32 and len(v):
            mag = np.abs(v)
            low = self._tmax * float(mag.max()) / 2.0**29  # smallest allowed
            if not (mag <= low).any() or low == 0.0 or not (
                    (mag <= low) & (mag > 0)).any():  # zeros are multiples of all
                if np.isfinite(low):
                    return np.add.reduceat(v, self._tstarts, axis=0,
                                           dtype=np.float64)
        return np.stack([np.bincount(t, weights=v[:, 0], minlength=nt),
                         np.bincount(t, weights=v[:, 1], minlength=nt)], axis=1)

    def command(self, commands: Sequence[int] | np.ndarray) -> np.ndarray:
        """Apply one controller action per team (indices into ``actions``) and
        advance the members one tick. Returns one atomic action per agent of the
        bottom world listed in :attr:`agents` (the bottom world is not stepped)."""
        if self._sensed is None:
            raise HFAError("Team.command: call sense(obs) first, once every tick")
        rows, lazy, copied = self._sensed, self._lazy, self._copied
        self._sensed = self._lazy = None
        cmd = np.array(commands, dtype=np.int64).reshape(-1)  # a copy: kept as _last
        last = self._last
        # the same commands as last tick (checked then; the usual case): no issue
        if cmd.shape != last.shape or cmd.tobytes() != last.tobytes():
            if cmd.shape != (self.n_teams,) or not (
                    cmd.view(np.uint64) <= self.idle).all():  # negatives: huge
                raise ValueError(
                    f"commands must be {self.n_teams} indices into "
                    f"{list(self.actions)}, got {cmd.tolist()}"
                )
            issue = (cmd != self.idle) & (cmd != last)
            if issue.any():
                self._issue(cmd, issue)
        self._last = cmd
        used = self._in_use
        extra = None
        if lazy is not None:  # the view's columns: only those its runtimes read
            got = self._reads_now
            if got is None or got[0] is not used:  # used changes on issues only
                got = self._reads_now = (used, self._reads_of(used))
            need, runtimes, later = got[1]
            own = lazy[0]
            direct = bool(runtimes)
            for rt in runtimes:
                direct = direct and rt.takes_extra(own)
            if direct:
                # the members' own columns read where they are (the world's
                # observation), the team-target ones from the view: no copy
                _fill(rows, lazy, copied, later)
                rows, extra = own, rows[:, own.shape[1]:]
            else:
                _fill(rows, lazy, copied, need)
        who_of = self._who_of()
        if who_of is None:  # one command for every member
            k = used[0]
            rt = self._runtimes[k] if k >= 0 else None
            if rt is not None:  # its actions as they are
                out = np.asarray(_step(rt, rows, None, extra), dtype=np.int64)
            else:
                out = np.full(len(self.members),
                              self._member_idle if k < 0 else self._atomic[k],
                              dtype=np.int64)
        else:
            out = np.full(len(self.members), self._member_idle, dtype=np.int64)
            for k, who in who_of:
                rt = self._runtimes[k]
                if rt is None:
                    out[who] = self._atomic[k]
                else:
                    out[who] = _step(rt, rows, who, extra)
        if isinstance(self.world, Team):
            if self._all_rows:  # every lower team, in order: ``out`` is their row
                return self.world.command(out)
            lower = np.full(self.world.n_teams, self.world.idle, dtype=np.int64)
            lower[self.members] = out
            return self.world.command(lower)
        return out

    def _issue(self, cmd: np.ndarray, issue: np.ndarray) -> None:
        """Issue ``cmd`` to the teams ``issue``: their members restart in the
        command's runtime; what depends on who runs what is worked out again."""
        self.current[issue] = cmd[issue]
        self.issued[np.flatnonzero(issue), cmd[issue]] += 1
        hit = issue[self.team_of]
        mc = self.current[self.team_of]
        for k in np.unique(cmd[issue]).tolist():
            rt = self._runtimes[k]
            if rt is not None:
                who = np.flatnonzero(hit & (mc == k))
                _restart(rt, who, agent_keys(self._rng, len(who)))
        self._in_use = np.unique(self.current).tolist()  # per team, not member
        self._who = None

    def _who_of(self) -> list[tuple[int, np.ndarray]] | None:
        """The members of each command in use, ``(command, members)``, built once
        each time a command is issued (None: one command for every member, or
        none yet)."""
        used = self._in_use
        if len(used) == 1:
            return None
        got = self._who
        if got is None or got[0] is not used:
            mc = self.current.take(self.team_of)
            got = self._who = (used, [(k, np.flatnonzero(mc == k)) for k in used
                                      if k >= 0])
        return got[1]

    def runtime(self, command: str) -> VectorRuntime | None:
        """The members' runtime of a command (None for an atomic command)."""
        return self._runtimes[self.actions.index(command)]

    def command_names(self) -> list[str | None]:
        """The command each team runs now (None before its first)."""
        return [self.commands[k].name if k >= 0 else None
                for k in self.current.tolist()]


# -------------------------------------------------------------------------- runner


class TeamRunner:
    """Runs a controller HFA on every team of ``team`` (one controller agent per
    team: a :class:`~hfa_marl.groups.Group` over the team world, so
    ``vectorized=False`` uses the reference :class:`~hfa_marl.runtime.Runner`) and
    the teams' members under their commands.

    ``act_array(obs)`` takes the bottom world's observations and returns the actions
    of the agents in ``indices``, like :meth:`Group.act_array`; ``act(obs)`` takes
    and returns PettingZoo dicts keyed by ``agent_ids`` (the env's possible agents,
    in the order of the bottom world's rows), like :meth:`Group.act`.
    """

    def __init__(
        self,
        controller: HFA | str,
        team: Team,
        *,
        bind: Mapping[str, str] | None = None,
        stochastic: bool = True,
        vectorized: bool = True,
        library: Mapping[str, HFA] | None = None,
        agent_ids: Sequence[str] | None = None,
    ):
        self.team = team
        #: the PettingZoo id of each row of the bottom world (for dicts)
        self.agent_ids = list(agent_ids) if agent_ids is not None else None
        self.group = Group(controller, team, bind=bind, stochastic=stochastic,
                           vectorized=vectorized, library=library)
        self.controller = self.group.behavior
        self.reset()

    @property
    def indices(self) -> np.ndarray:
        """Rows of the bottom world that ``act_array`` returns actions for."""
        return self.team.agents

    def reset(self, seed: int | None = None) -> None:
        """Start the controllers and the members over; ``seed`` fixes both."""
        team_seed, ctrl_seed = (np.random.default_rng(seed)
                                .integers(0, 2**63 - 1, size=2).tolist())
        self.team.reset_members(team_seed)
        self.group.reset(ctrl_seed)

    def act_array(self, obs: np.ndarray) -> np.ndarray:
        """One tick: observe the teams, the controllers choose commands, the members
        act. Returns actions aligned with :attr:`indices`."""
        rows = self.team.sense(obs)
        self.commands = self.group.act_array(rows)
        return self.team.command(self.commands)

    def act(self, observations: Mapping[str, np.ndarray]) -> dict[str, int]:
        """PettingZoo dict in, dict out: every agent of the env (a team's members
        act together, so all must be present, as they are until the episode
        ends)."""
        ids = self.agent_ids
        if ids is None:
            raise HFAError(
                "TeamRunner.act needs agent_ids (the env's possible agents); build "
                "it with hfa_marl.runner_for(controller, env)")
        if not observations:
            return {}
        arr = getattr(observations, "array", None)
        if arr is None or len(arr) != len(ids):
            missing = [a for a in ids if a not in observations]
            if missing:
                raise HFAError(
                    f"a team runs on every agent: no observation for {missing[:3]}")
            arr = np.asarray([observations[a] for a in ids])
        actions = self.act_array(arr)
        return dict(zip((ids[i] for i in self.indices.tolist()), actions.tolist(),
                        strict=True))
