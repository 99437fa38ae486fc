"""Training from demonstration: recording, training, the log, the shipped library."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from hfa_marl import (
    Constant,
    Group,
    HFAError,
    Runner,
    TrainingSession,
    ValidationError,
    load_library,
)
from hfa_marl.demonstrators import KeyboardDemonstrator, ScriptedDemonstrator
from hfa_marl.envs.episodes import Situation, demonstrate
from hfa_marl.envs.forager import HandCodedForager
from hfa_marl.envs.lessons import train_forage_hierarchy, train_go_to
from hfa_marl.envs.scripted import GoTo
from hfa_marl.envs.world import ForagingWorld

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def trained():
    return train_forage_hierarchy(0)


def test_records_transition_and_default_with_provenance():
    world = ForagingWorld(n_agents=1, n_waypoints=1, n_food_patches=0)
    obs = world.reset(0)
    s = TrainingSession(
        "go-to",
        ["rotate-left", "forward"],
        ["distance-to(A)", "angle-to(A)"],
        parameters=["A"],
    )
    s.start(world, 0, bind={"A": "waypoint-1"})
    assert s.act(obs[0], "forward") == world.actions.index("idle")  # start: a tick
    assert s.examples == []  # a press during start waits for the first transition
    a = s.act(obs[0], "forward")
    assert a == world.actions.index("forward")
    ex = s.examples
    assert [(e.state, e.next, e.default, e.done) for e in ex] == [
        ("start", "forward", False, False),
        ("forward", "forward", True, False),
    ]
    cols = [
        world.columns.index("distance-to(waypoint-1)"),
        world.columns.index("angle-to(waypoint-1)"),
    ]
    assert ex[0].features == tuple(float(v) for v in obs[0][cols])
    assert (ex[0].episode, ex[0].tick) == (0, 1)
    s.act(obs[0], None)  # no change, nothing recorded
    assert len(s.examples) == 2
    with pytest.raises(ValidationError, match="choices"):
        s.act(obs[0], "fly")
    with pytest.raises(ValidationError, match="choices"):
        s.act(obs[0], "start")


def test_a_press_on_the_start_tick_is_kept_for_the_first_transition():
    """A new user presses a key at once and then only on changes: nothing is lost."""
    world = ForagingWorld(n_agents=1, n_waypoints=1, n_food_patches=0)
    obs = world.reset(0)
    s = TrainingSession("go-to", ["rotate-left", "forward"],
                        ["distance-to(A)", "angle-to(A)"], parameters=["A"])
    s.start(world, 0, bind={"A": "waypoint-1"})
    assert s.act(obs[0], "rotate-left") == world.actions.index("idle")
    assert s.act(obs[0]) == world.actions.index("rotate-left")
    assert [(e.state, e.next, e.tick) for e in s.examples] == [
        ("start", "rotate-left", 1), ("rotate-left", "rotate-left", 1)]
    assert s.train().transitions[0].to == "rotate-left"  # no "no examples" error
    # a newer press at the first transition wins over the one held from start
    s.start(world, 0, bind={"A": "waypoint-1"})
    s.act(obs[0], "rotate-left")
    s.act(obs[0], "forward")
    assert s.current == "forward" and s.examples[-2].next == "forward"


def test_settings_are_logged_and_survive_resume(tmp_path):
    log = tmp_path / "s.jsonl"
    s = TrainingSession("x", ["forward"], [("food-below-me", "continuous")], log=log,
                        unlearn=False, radius=0.3)
    assert (s.unlearn, s.radius) == (False, 0.3)
    s.close()  # one writer at a time (the log is locked)
    again = TrainingSession.resume(log)
    assert (again.unlearn, again.radius) == (False, 0.3)
    again.unlearn = True  # a change mid-session is logged too
    again.close()
    assert TrainingSession.resume(log).unlearn is True
    with pytest.raises(ValidationError, match="'radius' setting"):
        TrainingSession("y", ["forward"], [("food-below-me", "continuous")],
                        radius=-1)
    with pytest.raises(ValidationError, match="unknown setting 'radiuss'"):
        TrainingSession("y", ["forward"], [("food-below-me", "continuous")],
                        radiuss=1)


def test_train_drops_unreached_states_and_keeps_parameters_unbound(trained):
    s = train_go_to(0, episodes=3)
    h = s.train()
    assert h.parameters == ("A",)
    assert {st.name for st in h.states} <= {
        "start",
        "rotate-left",
        "rotate-right",
        "forward",
        "done",
    }
    s2 = TrainingSession(
        "two", ["forward", "rotate-left"], [("food-below-me", "continuous")]
    )
    world = ForagingWorld(n_agents=1)
    obs = world.reset(0)
    s2.start(world, 0)
    s2.act(obs[0])
    s2.act(obs[0], "forward")
    h2 = s2.train()
    assert h2.state_names == ("start", "forward", "done") or h2.state_names == (
        "start",
        "forward",
    )
    assert isinstance(h2.transitions[0], Constant)
    with pytest.raises(HFAError, match="start"):
        TrainingSession("x", ["forward"], ["food-below-me"]).train()


def test_session_runs_library_behaviors_as_the_runtime_does(trained):
    """Demonstrating 'stay in harvest' gives the same actions as running harvest."""
    harvest = trained["harvest"]
    s = TrainingSession("wrap", ["harvest"], [], library=trained)
    w1, w2 = ForagingWorld(n_agents=1), ForagingWorld(n_agents=1)
    o1, o2 = w1.reset(3), w2.reset(3)
    ref = Runner(harvest, w2)
    ref.reset(0)
    s.start(w1, 0)
    s.act(o1[0], None)  # the session's own start tick (idle: the world is unchanged)
    ours, theirs = [], []
    for t in range(300):
        a = s.act(o1[0], "harvest" if t == 0 else None)
        b = ref.step(o2[0])
        ours.append(a)
        theirs.append(b)
        o1, *_ = w1.step(np.array([a]))
        o2, *_ = w2.step(np.array([b]))
    assert ours == theirs
    assert w1.stored[0] == w2.stored[0] == w1.config.capacity  # it did harvest


def test_scripted_demonstrator_mistakes_are_seeded():
    class Always(ScriptedDemonstrator):
        choices = ("a", "b", "c")

        def want(self, f, current, done):
            return "a"

    def presses(seed):
        d = Always(error_rate=0.5, seed=seed)
        return [d.choose({}, "b", False) for _ in range(200)], d

    p1, d1 = presses(1)
    p2, _ = presses(1)
    assert p1 == p2
    assert 60 < d1.mistakes < 140
    assert set(p1) == {"a", "c"}
    with pytest.raises(ValueError, match="error_rate"):
        Always(error_rate=1.5)


def test_keyboard_demonstrator_takes_one_key_a_tick():
    k = KeyboardDemonstrator()
    k.press("forward")
    k.press("done")
    assert [k.choose({}, "start", False) for _ in range(3)] == ["forward", "done", None]


def test_log_replays_into_an_equal_session(tmp_path):
    log = tmp_path / "go-to.jsonl"
    s = train_go_to(0, episodes=3, log_dir=tmp_path)
    s.close()  # one writer at a time (the log is locked)
    again = TrainingSession.resume(log)
    assert again.examples == s.examples
    assert again.train() == s.train()
    # a torn last line (a kill mid-write) is dropped, the rest kept
    with open(log, "ab") as fh:
        fh.write(b'{"type":"example","id":99')
    torn = TrainingSession.resume(log)
    assert torn.examples == s.examples
    assert log.read_bytes().endswith(b"\n")


def test_log_of_another_session_is_refused(tmp_path):
    log = tmp_path / "x.jsonl"
    train_go_to(0, episodes=1, log_dir=tmp_path)
    (tmp_path / "go-to.jsonl").rename(log)
    with pytest.raises(ValidationError, match="different session"):
        TrainingSession("other", ["forward"], ["food-below-me"], log=log)


KILLED = textwrap.dedent("""
    import sys, time
    from hfa_marl.envs.episodes import Situation, demonstrate
    from hfa_marl.envs.scripted import GoTo
    from hfa_marl.envs.world import ForagingWorld
    from hfa_marl import TrainingSession

    class Slow(GoTo):
        def choose(self, f, current, done, upcoming=None):
            time.sleep(0.002)
            return super().choose(f, current, done, upcoming)

    s = TrainingSession("go-to", ["rotate-left", "rotate-right", "forward"],
                        ["distance-to(A)", "angle-to(A)"], parameters=["A"],
                        log=sys.argv[1])
    world = ForagingWorld(n_agents=1, n_food_patches=0, n_waypoints=1)
    for ep in range(1000):
        demonstrate(s, Situation(world, ep, {"A": "waypoint-1"}, max_ticks=300),
                    Slow("waypoint-1"))
""")


def test_session_killed_mid_run_resumes_with_nothing_lost(tmp_path):
    log = tmp_path / "killed.jsonl"
    proc = subprocess.Popen([sys.executable, "-c", KILLED, str(log)])
    try:
        deadline = time.time() + 60
        while time.time() < deadline:
            assert proc.poll() is None, "the demonstrating subprocess died by itself"
            if log.exists() and log.read_bytes().count(b'"type":"example"') >= 40:
                break
            time.sleep(0.05)
        else:
            pytest.fail("the subprocess made no examples")
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    lines = [
        json.loads(x)
        for x in log.read_bytes().splitlines()
        if x.strip() and x.endswith(b"}")
    ]
    logged = [x for x in lines if x["type"] == "example"]
    s = TrainingSession.resume(log)
    assert len(s.examples) >= 40
    assert [e.id for e in s.examples] == [x["id"] for x in logged][: len(s.examples)]
    # it goes on where it stopped: new examples get fresh ids and are logged too
    world = ForagingWorld(n_agents=1, n_food_patches=0, n_waypoints=1)
    before = len(s.examples)
    demonstrate(s, Situation(world, 5000, {"A": "waypoint-1"}), GoTo("waypoint-1"))
    assert len(s.examples) > before
    ids = [e.id for e in s.examples]
    assert len(set(ids)) == len(ids)
    assert TrainingSession.resume(log).examples == s.examples


@pytest.mark.slow
def test_shipped_library_regenerates_identically(tmp_path):
    from hfa_marl.cli import main

    assert main(["library", "build", "--out", str(tmp_path), "--seed", "0", "-q"]) == 0
    shipped = REPO / "library"
    names = sorted(p.name for p in shipped.glob("*.json"))
    assert names == sorted(p.name for p in tmp_path.glob("*.json"))
    for name in [*names, "library.manifest"]:  # the manifest pins every child
        assert (tmp_path / name).read_text() == (shipped / name).read_text(), name
    assert sorted(load_library()) == sorted(p[:-5] for p in names)


def yield_of(policy, n, seed, ticks=1000):
    world = ForagingWorld(n_agents=n, max_cycles=ticks, food_per_patch=2 * n)
    obs = world.reset(seed)
    act = policy(world, seed)
    total = 0.0
    for _ in range(ticks):
        obs, r, _, _ = world.step(act(obs))
        total += float(r.sum())
    return total


def learned(world, seed):
    g = Group(load_library()["forage"], world)
    g.reset(seed)
    return g.act_array


def hand_coded(world, seed):
    f = HandCodedForager(
        world.columns,
        world.actions,
        world.config.capacity,
        turn_rate=world.config.turn_rate,
    )
    f.reset(world.n_agents)
    return f.act


@pytest.mark.slow
@pytest.mark.parametrize("n", [10, 200])
def test_learned_forage_reaches_95_percent_of_hand_coded_on_unseen_layouts(n):
    """20 random layouts the demonstrators never saw (training used seeds from
    another stream); food scales with the agents (20 units a patch per 10 agents)."""
    seeds = range(10_000, 10_020)
    ours = sum(yield_of(learned, n, s) for s in seeds)
    base = sum(yield_of(hand_coded, n, s) for s in seeds)
    assert ours >= 0.95 * base, (ours, base)
