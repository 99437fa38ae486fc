"""The behavior library: round trips, atomic saves, and every kind of bad file."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import numpy as np
import pytest

from hfa_marl import (
    HFA,
    DecisionTree,
    HFAError,
    Library,
    LibraryError,
    State,
    Tree,
    hand_written,
    load_library,
)
from hfa_marl.library import default_library_path, dumps


def goto() -> HFA:
    rng = np.random.default_rng(0)
    x = np.column_stack(
        [rng.uniform(0, 10, 60), rng.uniform(-np.pi, np.pi, 60), np.zeros(60)]
    )
    y = np.where(
        x[:, 0] < 2,
        "done",
        np.where(
            np.abs(x[:, 1]) < 0.3, "forward", np.where(x[:, 1] > 0, "left", "right")
        ),
    )
    tree = DecisionTree(kinds=["continuous", "toroidal", "categorical"]).fit(x, y)
    return hand_written(
        "go-to",
        [
            ("forward", "forward"),
            ("left", "rotate-left"),
            ("right", "rotate-right"),
            ("done", "done"),
        ],
        [("distance-to(A)", "continuous"), ("angle-to(A)", "toroidal")],
        {
            "start": "forward",
            "forward": Tree(tree),
            "left": Tree(tree),
            "right": Tree(tree),
        },
        parameters=["A"],
    )


def harvest(g: HFA) -> HFA:
    return hand_written(
        "harvest",
        [
            State("go-to", g, {"A": "nearest-food"}),
            ("load", "load-food"),
            ("done", "done"),
        ],
        [("food-below-me", "continuous")],
        {"start": "go-to", "go-to": "load", "load": "done"},
    )


@pytest.fixture
def lib_dir(tmp_path: Path) -> Path:
    g = goto()
    Library([harvest(g)]).save(tmp_path / "lib")
    return tmp_path / "lib"


def test_round_trip_is_exact(lib_dir: Path):
    lib = load_library(lib_dir)
    assert sorted(lib) == ["go-to", "harvest"]
    assert lib["harvest"].states[1].behavior is lib["go-to"]
    g = goto()
    assert lib["go-to"] == g
    again = lib_dir.parent / "again"
    lib.save(again)
    for p in lib_dir.glob("*.json"):
        assert (again / p.name).read_text() == p.read_text()
    assert load_library(again)["harvest"] == lib["harvest"]


def test_save_is_atomic_and_leaves_no_temporaries(lib_dir: Path):
    lib = load_library(lib_dir)
    lib.save()
    assert sorted(p.name for p in lib_dir.iterdir()) == [
        ".library.lock", "go-to.json", "harvest.json", "library.manifest"]


def snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in folder.iterdir()}


class Crash(OSError):
    """The disk fills up (or the power goes) while the library is being saved."""


@pytest.mark.parametrize("where", ["write", "stage", "commit"])
def test_a_save_that_fails_midway_leaves_the_old_files_and_no_temporaries(
    lib_dir: Path, monkeypatch, where
):
    """The save fails before its commit point (the manifest's rename): while the new
    harvest is half written (``write``), when it is renamed to its staged name
    (``stage``), or when the new manifest is renamed into place (``commit``). go-to
    is unchanged; harvest changed and must keep its old text. (Kills at every
    point: tests/test_faults.py.)"""
    before = snapshot(lib_dir)
    lib = load_library(lib_dir)
    old = lib["harvest"]
    changed = HFA(old.name, old.states, old.features, old.transitions,
                  old.parameters, description="changed")
    lib.add(changed, replace=True)

    files = []  # the files whose write failed
    real_replace, real_fdopen, real_mkstemp = os.replace, os.fdopen, tempfile.mkstemp
    temporaries = {}  # fd -> path of each temporary file the save makes

    def recording_mkstemp(*args, **kwargs):
        fd, path = real_mkstemp(*args, **kwargs)
        temporaries[fd] = Path(path)
        return fd, path

    def failing_replace(src, dst, *args, **kwargs):
        name = Path(dst).name
        if (where == "stage" and name.startswith(".harvest.")) or (
                where == "commit" and name == "library.manifest"):
            files.append(name)
            raise Crash("no space left on device")
        return real_replace(src, dst, *args, **kwargs)

    class HalfWriter:
        def __init__(self, fh):
            self.fh = fh

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            self.fh.close()
            return False

        def write(self, text):
            self.fh.write(text[: len(text) // 2])
            self.fh.flush()
            files.append("harvest")
            raise Crash("no space left on device")

        def __getattr__(self, name):
            return getattr(self.fh, name)

    def failing_fdopen(fd, *args, **kwargs):
        fh = real_fdopen(fd, *args, **kwargs)
        tmp = temporaries.get(fd)
        if where == "write" and tmp is not None and tmp.name.startswith(".harvest."):
            return HalfWriter(fh)
        return fh

    monkeypatch.setattr(tempfile, "mkstemp", recording_mkstemp)
    monkeypatch.setattr(os, "replace", failing_replace)
    monkeypatch.setattr(os, "fdopen", failing_fdopen)
    with pytest.raises(Crash):
        lib.save()
    assert len(files) == 1, "the failure was not injected"
    monkeypatch.undo()
    assert snapshot(lib_dir) == before  # the same names, the old bytes
    assert load_library(lib_dir)["harvest"] == old
    # and the next save goes through
    lib.save()
    assert load_library(lib_dir)["harvest"].description == "changed"
    assert sorted(p.name for p in lib_dir.iterdir()) == sorted(before)


def test_library_error_is_a_value_error_and_hfa_error():
    assert issubclass(LibraryError, ValueError)
    assert issubclass(LibraryError, HFAError)


def test_add_refuses_a_different_behavior_under_a_taken_name():
    lib = Library([goto()])
    other = hand_written("go-to", [("fwd", "forward")], [], {"start": "fwd"})
    with pytest.raises(LibraryError, match="already holds"):
        lib.add(other)
    lib.add(other, replace=True)
    assert lib["go-to"] == other


#: the shipped behaviors and their parameters (README: "The shipped library")
SHIPPED = {
    "go-to": ("A",),
    "harvest": (),
    "deposit": (),
    "forage": (),
    "forage-team": (),
    "wall-follow": (),
    "circumnavigate": (),
    "orbit-left": ("A",),
    "orbit-right": ("A",),
    "figure-eight": ("A", "B"),
    # limited sight and recruiting teams
    "explore": (),
    "harvest-at": ("A",),
    "forage-search": (),
    "forage-recruit": (),
    # trained with the group in the loop
    "disperse": (),
    "aggregate": (),
    "go-to-crowd": ("A",),
    "harvest-crowd": (),
    "deposit-crowd": (),
    "forage-crowd": (),
}
#: controllers command teams of the world's agents rather than acting themselves
CONTROLLERS = {"forage-team", "forage-recruit"}


def child(h: HFA, state: str) -> tuple[str, dict[str, str]]:
    s = h.states[h.state_index(state)]
    return s.behavior_name, dict(s.bindings)


def test_shipped_library_loads():
    lib = load_library()
    assert isinstance(lib, Library)
    assert lib.path == default_library_path()
    assert {name: lib[name].parameters for name in lib} == SHIPPED
    # the paper's three levels: forage -> harvest/deposit -> go-to(A)
    forage, harvest, deposit, go_to = (
        lib[n] for n in ("forage", "harvest", "deposit", "go-to")
    )
    assert forage.state_names == ("start", "harvest", "deposit")
    assert child(forage, "harvest") == ("harvest", {})
    assert child(forage, "deposit") == ("deposit", {})
    assert forage.states[1].behavior is harvest
    assert forage.states[2].behavior is deposit
    assert child(harvest, "go-to") == ("go-to", {"A": "nearest-food"})
    assert child(deposit, "go-to") == ("go-to", {"A": "station"})
    assert harvest.states[harvest.state_index("go-to")].behavior is go_to
    assert deposit.states[deposit.state_index("go-to")].behavior is go_to
    assert (forage.depth(), harvest.depth(), deposit.depth(), go_to.depth()) == (
        3, 2, 2, 1
    )
    assert forage.descendant_names() == {"harvest", "deposit", "go-to"}
    assert forage.atomic_behaviors() == {
        "idle", "forward", "rotate-left", "rotate-right", "load-food", "unload-food"
    }
    assert "load-food" in harvest.state_names and harvest.done_index is not None
    assert "unload-food" in deposit.state_names and deposit.done_index is not None
    assert go_to.done_index is not None and not list(go_to.children())
    assert [f.name for f in go_to.features] == ["distance-to(A)", "angle-to(A)"]
    assert child(lib["figure-eight"], "orbit-left") == ("orbit-left", {"A": "A"})
    assert child(lib["figure-eight"], "orbit-right") == ("orbit-right", {"A": "B"})
    # the team controller commands the members to harvest or deposit
    team = lib["forage-team"]
    assert {s.behavior_name for s in team.states[1:]} == {"harvest", "deposit"}
    assert all(f.name.startswith("team-") for f in team.features)


@pytest.mark.parametrize("name", sorted(SHIPPED))
def test_each_shipped_behavior_runs_on_a_world_with_every_sense(name):
    """Every shipped behavior grounds and runs (through the one factory, so the
    controllers run as teams): on the default world with the crowd senses and the
    food-in-sight column switched on (sight beyond the arena changes nothing else),
    which the group and search behaviors read."""
    from hfa_marl.controllers import TeamRunner
    from hfa_marl.envs.world import ForagingWorld
    from hfa_marl.runners import runner_for

    lib = load_library()
    behavior = lib[name]
    world = ForagingWorld(sense_agents=True, sight_range=1e4)
    runner = runner_for(behavior, world, library=lib, team_size=5,
                        bind=dict.fromkeys(behavior.parameters, "station"))
    assert isinstance(runner, TeamRunner) == (name in CONTROLLERS)
    obs = world.reset(seed=3)
    runner.reset(seed=3)
    allowed = {world.actions.index(a) for a in behavior.atomic_behaviors()
               if a in world.actions}
    for c in getattr(getattr(runner, "team", None), "commands", ()):
        b = c.behavior
        allowed |= {world.actions.index(a) for a in
                    (b.atomic_behaviors() if isinstance(b, HFA) else {b, "idle"})}
    for _ in range(20):
        actions = runner.act_array(obs)
        assert actions.shape == (world.n_agents,)
        assert np.issubdtype(actions.dtype, np.integer)
        assert set(actions.tolist()) <= allowed, name
        obs, *_ = world.step(actions)


def edit(lib_dir: Path, name: str, fn) -> None:
    """Edit a behavior file by hand; the manifest goes, as it would have to (a
    hand-edited file no longer matches it: tests/test_faults.py), so the folder
    loads as one without a manifest and the file's content is what is checked."""
    p = lib_dir / f"{name}.json"
    data = json.loads(p.read_text())
    fn(data)
    p.write_text(json.dumps(data))
    (lib_dir / "library.manifest").unlink(missing_ok=True)


def tree_of(data: dict) -> dict:
    return next(t["tree"] for t in data["transitions"] if t["kind"] == "tree")


BAD = {
    "missing field": (lambda d: d.pop("states"), "states: missing field"),
    "mistyped field": (
        lambda d: d.__setitem__("features", "x"),
        "features: expected a list",
    ),
    "mistyped state": (
        lambda d: d["states"][1].__setitem__("name", 3),
        r"states\[1\].name: expected a string",
    ),
    "unknown schema": (lambda d: d.__setitem__("schema", 99), "schema: unknown schema"),
    "unknown feature kind": (
        lambda d: d["features"][0].__setitem__("kind", "angular"),
        r"features\[0\].kind: unknown feature kind 'angular'",
    ),
    "bad feature name": (
        lambda d: d["features"][0].__setitem__("name", "dist(("),
        r"features\[0\].name",
    ),
    "unknown transition": (
        lambda d: d["transitions"][0].__setitem__("kind", "magic"),
        r"transitions\[0\].kind",
    ),
    "into start": (
        lambda d: d["transitions"][0].__setitem__("to", "start"),
        r"transitions\[0\].*only the done state",
    ),
    "unknown field": (
        lambda d: d["transitions"][1].__setitem__("to", "start"),
        r"transitions\[1\]: unknown field 'to'",
    ),
    "node index out of range": (
        lambda d: _first_split(tree_of(d)).__setitem__("inside", 999),
        "999",
    ),
    "leaf index out of range": (
        lambda d: next(n for n in tree_of(d)["nodes"] if "leaf" in n).__setitem__(
            "leaf", 99
        ),
        "99",
    ),
    "class counts of the wrong length": (
        lambda d: tree_of(d)["leaves"][0].append(1.0),
        r"leaves\[0\]",
    ),
    "class that is not a state": (
        lambda d: tree_of(d)["classes"].__setitem__(0, "fly"),
        "unknown state 'fly'",
    ),
    "NaN threshold": (
        lambda d: _first_split(tree_of(d)).__setitem__("lo", float("nan")),
        "(?i)nan",
    ),
}


def _first_split(tree: dict) -> dict:
    for node in tree["nodes"]:
        if node.get("feature", -1) >= 0:
            return node
    raise AssertionError("no split node")


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_go_to_file_is_a_library_error_naming_file_and_path(lib_dir, case):
    fn, pattern = BAD[case]
    edit(lib_dir, "go-to", fn)
    with pytest.raises(LibraryError, match=pattern) as info:
        load_library(lib_dir)
    assert "go-to.json" in str(info.value)


def test_unknown_behavior(lib_dir):
    edit(lib_dir, "harvest", lambda d: d["states"][1].__setitem__("hfa", "go-too"))
    with pytest.raises(
        LibraryError,
        match=r"harvest.json: states\[1\].hfa: behavior "
        r"'go-too' is not in the library; known",
    ):
        load_library(lib_dir)


def test_unbound_parameter(lib_dir):
    edit(lib_dir, "harvest", lambda d: d["states"][1].pop("bindings"))
    with pytest.raises(LibraryError, match=r"harvest.json: states\[1\].*not bound"):
        load_library(lib_dir)


def test_recursion_cycle(lib_dir):
    def loop(d):
        d["states"].append({"name": "h", "hfa": "harvest"})
        d["transitions"].append({"kind": "constant", "to": "h"})

    edit(lib_dir, "go-to", loop)
    with pytest.raises(LibraryError, match="recursion cycle"):
        load_library(lib_dir)


@pytest.mark.parametrize(
    "content",
    [
        b'{"schema": 1, "name": "go-to", "sta',
        b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR",
        b"",
        b"[1, 2]",
        b"{not json}",
    ],
)
def test_truncated_binary_or_invalid_files(lib_dir, content):
    (lib_dir / "go-to.json").write_bytes(content)
    (lib_dir / "library.manifest").unlink()  # a hand edit (see edit())
    with pytest.raises(LibraryError, match="go-to.json"):
        load_library(lib_dir)


def test_name_must_match_file(lib_dir):
    edit(lib_dir, "go-to", lambda d: d.__setitem__("name", "goto"))
    with pytest.raises(LibraryError, match="does not match the file name"):
        load_library(lib_dir)


def test_missing_folder(tmp_path):
    with pytest.raises(LibraryError, match="no such library folder"):
        load_library(tmp_path / "nope")


def test_loading_is_all_or_nothing(lib_dir):
    before = {p.name: p.read_bytes() for p in lib_dir.iterdir()}
    (lib_dir / "broken.json").write_text("{")
    with pytest.raises(LibraryError, match="broken.json"):
        load_library(lib_dir)
    # nothing was rewritten or removed
    for name, data in before.items():
        assert (lib_dir / name).read_bytes() == data


def test_hand_written_function_cannot_be_saved(tmp_path):
    h = hand_written(
        "f", [("fwd", "forward")], [], {"start": "fwd", "fwd": lambda f, d: "fwd"}
    )
    with pytest.raises(LibraryError, match="cannot be saved"):
        Library([h]).save(tmp_path)
    assert list(tmp_path.iterdir()) == []


def test_dumps_is_stable():
    g = goto()
    assert dumps(g) == dumps(HFA.from_json(json.loads(dumps(g)), {}))


def test_save_refuses_a_parent_that_runs_a_replaced_child(tmp_path):
    g = goto()
    lib = Library([harvest(g)])
    other = hand_written("go-to", [("fwd", "forward")], [], {"start": "fwd"},
                         parameters=["A"])
    lib.add(other, replace=True)
    with pytest.raises(LibraryError, match="runs a different 'go-to'"):
        lib.save(tmp_path / "x")
    assert not (tmp_path / "x").exists()
    lib.add(harvest(other), replace=True)  # rebuilt on the new child: fine
    assert sorted(load_library(lib.save(tmp_path / "x"))) == ["go-to", "harvest"]
