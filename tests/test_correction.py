"""Correction while autonomous, unlearning (noise vs undersampling), undo, report."""

from __future__ import annotations

import numpy as np
import pytest

from hfa_marl import TrainingSession
from hfa_marl.envs import lessons as curriculum
from hfa_marl.envs.world import ForagingWorld


def go_to_session(log=None) -> TrainingSession:
    """A hand-fed go-to: forward when the target is ahead, rotate-left when it is to
    the left; and one bad press (rotate-left with the target dead ahead, far away)."""
    s = TrainingSession(
        "go-to",
        ["rotate-left", "rotate-right", "forward"],
        [("distance-to(A)", "continuous"), ("angle-to(A)", "toroidal")],
        parameters=["A"],
        log=log,
    )
    rng = np.random.default_rng(0)
    for _ in range(12):
        d = float(rng.uniform(10, 40))
        s.record("forward", (d, float(rng.uniform(-0.2, 0.2))), "forward", default=True)
        s.record("forward", (d, float(rng.uniform(0.6, 1.2))), "rotate-left")
        s.record("rotate-left", (d, 0.0), "forward")
        s.record("rotate-left", (d, 1.0), "rotate-left", default=True)
        s.record("start", (d, 0.0), "forward")
    # the mistake: a press of rotate-left at (30, 0.05), and its default
    s.record("forward", (30.0, 0.05), "rotate-left", tick=999)
    s.record("rotate-left", (30.0, 0.05), "rotate-left", default=True, tick=999)
    return s


def test_noise_is_found_and_removed_and_undone(tmp_path):
    s = go_to_session(log=None)
    before = len(s.examples)
    c = s.correct("forward", (30.5, 0.04), False, wrong="rotate-left", right="forward")
    assert c.kind == "noise"
    assert {(e.state, e.next, e.tick) for e in c.removed} == {
        ("forward", "rotate-left", 999),
        ("rotate-left", "rotate-left", 999),
    }
    assert [e.correction for e in c.added] == [True, True]
    assert c.added[0].state == "forward" and c.added[0].next == "forward"
    assert len(s.examples) == before - 2 + 2
    assert {e.id for e in s.removed} == {e.id for e in c.removed}
    restored = s.undo()
    assert sorted(restored) == sorted(e.id for e in c.removed)
    assert len(s.examples) == before + 2
    assert s.undo() == []


def test_undersampling_only_adds(tmp_path):
    s = go_to_session()
    # nothing labelled rotate-right anywhere near: the tree just had too few examples
    c = s.correct(
        "forward", (5.0, -0.9), False, wrong="rotate-left", right="rotate-right"
    )
    assert c.kind == "undersampling"
    assert c.removed == ()
    assert len(c.added) == 2


def test_plain_correction_keeps_the_bad_examples():
    s = go_to_session()
    s.unlearn = False
    c = s.correct("forward", (30.5, 0.04), False, wrong="rotate-left", right="forward")
    assert c.kind == "undersampling" and c.removed == ()
    assert any(e.tick == 999 for e in s.examples)


def test_removals_survive_the_log(tmp_path):
    log = tmp_path / "go-to.jsonl"
    lesson = curriculum.go_to_lesson(error_rate=0.3, seed=1, log_dir=tmp_path)
    lesson.teach(np.random.default_rng(1), 4)
    s = lesson.session
    trainer = curriculum.corrector(lesson.demonstrator)
    made = lesson.correct(np.random.default_rng(2), 4, trainer, 5, unlearn=True)
    assert made == len(s.corrections) > 0
    again = TrainingSession.resume(log)
    assert [e.id for e in again.examples] == [e.id for e in s.examples]
    assert {e.id for e in again.removed} == {e.id for e in s.removed}


def test_autonomous_choice_is_a_correction_of_the_state_it_was_in():
    lesson = curriculum.go_to_lesson(seed=0)
    s = lesson.teach(np.random.default_rng(0), 5)
    s.autonomous()
    world = ForagingWorld(n_agents=1, n_food_patches=0, n_waypoints=1)
    obs = world.reset(7)
    s.start(world, 0, bind={"A": "waypoint-1"})
    s.act(obs[0])  # start
    n = len(s.examples)
    s.act(obs[0])  # the learned HFA decides: no example
    assert len(s.examples) == n
    state = s.current
    wrong = "rotate-left" if s.upcoming != "rotate-left" else "rotate-right"
    s.act(obs[0], wrong)
    c = s.corrections[-1]
    assert c.state == state and c.right == wrong
    assert s.examples[-2].correction and s.examples[-2].state == state


def test_report_tells_the_trainer_what_is_missing():
    s = TrainingSession(
        "h",
        ["load-food", "forward", "rotate-left"],
        [("food-below-me", "continuous"), ("food-stored-in-me", "continuous")],
    )
    for k in range(6):
        s.record("start", (1.0, float(k)), "load-food")
        s.record("load-food", (1.0, float(k)), "load-food", default=True)
    s.record("load-food", (1.0, 9.0), "rotate-left")
    r = s.report()
    assert "rotate-left" not in r.never_demonstrated
    assert "forward" in r.never_demonstrated and "done" in r.never_demonstrated
    assert r.constant_features == ("food-below-me",)
    by = {x.state: x for x in r.states}
    assert by["start"].examples == 6 and by["start"].accuracy == 1.0
    assert by["load-food"].examples == 7
    text = str(r)
    assert "never demonstrated" in text and "never varied" in text


@pytest.mark.parametrize("unlearn", [False, True])
def test_correct_hierarchy_runs_and_counts(unlearn):
    _, lessons = curriculum.forage_curriculum(
        0, budget=curriculum.Budget(3, 3, 3, 1), error_rate=0.2
    )
    lib2, made = curriculum.correct_hierarchy(lessons, 6, unlearn=unlearn, episodes=3)
    assert 0 < made <= 6
    assert sorted(lib2) == ["deposit", "forage", "go-to", "harvest"]
    kinds = {c.kind for les in lessons.values() for c in les.session.corrections}
    if not unlearn:
        assert kinds == {"undersampling"}


def test_resume_restores_undo_corrections_and_settings(tmp_path):
    log = tmp_path / "g.jsonl"
    s = go_to_session(log=log)
    c = s.correct("forward", (30.5, 0.04), False, wrong="rotate-left", right="forward")
    assert c.kind == "noise"
    s.close()  # one writer at a time (the log is locked)
    again = TrainingSession.resume(log)
    assert len(again.corrections) == 1 and again.corrections[0].kind == "noise"
    assert {e.id for e in again.corrections[0].removed} == {e.id for e in c.removed}
    assert sorted(again.undo()) == sorted(e.id for e in c.removed)
    assert TrainingSession.resume(log).removed == []


def test_resume_keeps_the_training_settings(tmp_path):
    log = tmp_path / "s.jsonl"
    TrainingSession("x", ["forward"], [("food-below-me", "continuous")], log=log,
                    min_leaf=3, seed=7, prune=False)
    again = TrainingSession.resume(log)
    assert (again.min_leaf, again.seed, again.prune) == (3, 7, False)
    assert TrainingSession.resume(log, min_leaf=2).min_leaf == 2
