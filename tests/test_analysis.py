"""Batch evaluation and records: the same seeds give the same records on every
executor (in process, a process pool, a thread pool, a Dask cluster)."""

from __future__ import annotations

import json
import pickle
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from hfa_marl import Function, GroundingError, HFAError, hand_written, load_library
from hfa_marl.analysis import (
    RecordsError,
    evaluate,
    format_table,
    load_records,
    save_records,
    summarize,
)
from hfa_marl.analysis.evaluate import episodes, run_episode

TINY = {"n_agents": (2, 4), "seeds": 2, "ticks": 40, "progress": False}


def strip(records):
    return [{k: v for k, v in r.items() if k != "wall_time"} for r in records]


@pytest.fixture(scope="module")
def lib_dir(tmp_path_factory) -> Path:
    from hfa_marl.envs.lessons import train_forage_hierarchy

    path = tmp_path_factory.mktemp("lib")
    train_forage_hierarchy(0).save(path)
    return path


# ------------------------------------------------------------------- evaluate


def test_records_are_tidy_sorted_and_json_safe():
    recs = evaluate(["random", "hand-coded"], **TINY, max_workers=0)
    assert [(r["behavior"], r["n_agents"], r["seed"]) for r in recs] == [
        (b, n, s) for b in ("random", "hand-coded") for n in (2, 4) for s in (0, 1)
    ]
    for r in recs:
        assert set(r) == {"behavior", "n_agents", "seed", "ticks", "variant",
                          "team_size", "food", "yield", "yield_per_agent",
                          "wall_time"}
        assert r["ticks"] == 40 and r["wall_time"] > 0
        assert r["yield_per_agent"] == r["yield"] / r["n_agents"]
    json.dumps(recs, allow_nan=False)


def test_yield_is_the_sum_of_rewards_of_the_same_episode():
    from hfa_marl.envs import ForagingWorld, HandCodedForager

    rec = evaluate("hand-coded", n_agents=5, seeds=[3], ticks=300, progress=False,
                   max_workers=0)[0]
    world = ForagingWorld(n_agents=5, max_cycles=300)
    forager = HandCodedForager(world.columns, world.actions, capacity=5,
                               no_food_distance=world.no_food_distance)
    forager.reset(5)
    obs, total = world.reset(3), 0.0
    for _ in range(300):
        obs, rewards, _, _ = world.step(forager.act(obs))
        total += float(rewards.sum())
    assert rec["yield"] == total > 0
    assert rec["food"] == 120


def test_same_seeds_same_records_in_process_and_on_a_process_pool(lib_dir):
    lib = load_library(lib_dir)
    here = evaluate([lib["forage"], "random"], **TINY, max_workers=0)
    pool = evaluate(["forage", "random"], **TINY, library=lib_dir)
    assert strip(here) == strip(pool)
    assert {r["behavior"] for r in pool} == {"forage", "random"}


def test_a_given_executor_is_used_and_left_running(lib_dir):
    with ThreadPoolExecutor(2) as ex:
        recs = evaluate("forage", **TINY, library=lib_dir, executor=ex)
        assert ex.submit(lambda: 7).result() == 7  # not shut down
    assert strip(recs) == strip(evaluate("forage", **TINY, library=lib_dir,
                                         max_workers=0))


def test_dask_local_cluster_gives_the_same_records(lib_dir, tmp_path):
    dask = pytest.importorskip("dask")
    distributed = pytest.importorskip("dask.distributed")
    args = {**TINY, "n_agents": (3,), "library": lib_dir}
    with dask.config.set({"temporary-directory": str(tmp_path)}), \
            distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                     dashboard_address="127.0.0.1:0") as cluster, \
            distributed.Client(cluster) as client:
        on_dask = evaluate(["forage", "hand-coded"], executor=client.get_executor(
            pure=False), **args)
    here = evaluate(["forage", "hand-coded"], max_workers=0, **args)
    assert strip(on_dask) == strip(here)
    assert len(on_dask) == 4


def test_env_variants_become_columns(lib_dir):
    recs = evaluate("hand-coded", n_agents=3, seeds=[0], ticks=20, progress=False,
                    max_workers=0,
                    env_kwargs=[{"arena_size": 60.0}, {"arena_size": 80.0,
                                                        "n_food_patches": 2}])
    assert [(r["variant"], r["env.arena_size"], r["env.n_food_patches"])
            for r in recs] == [(0, 60.0, 6), (1, 80.0, 2)]
    assert recs[1]["food"] == 40


def test_episodes_carry_the_hfa_as_json_and_pickle(lib_dir):
    forage = load_library(lib_dir)["forage"]
    (ep,) = episodes(forage, n_agents=2, seeds=[0], ticks=5)
    names = [name for name, _ in ep.hierarchy]
    assert names[-1] == "forage"
    assert set(names) == {"go-to", "harvest", "deposit", "forage"}
    assert names.index("go-to") < names.index("harvest")  # children first
    assert ep.hfa is None
    assert run_episode(pickle.loads(pickle.dumps(ep)))["ticks"] == 5


def test_hfas_pickle(lib_dir):
    """HFAs go to process-pool workers as they are (State rebuilds its bindings)."""
    forage = load_library(lib_dir)["forage"]
    assert pickle.loads(pickle.dumps(forage)) == forage


def _hand_written():
    return hand_written("spin", [("turn", "rotate-left")], [], {
        "start": "turn", "turn": Function(lambda f, d: "turn", returns=("turn",))})


def test_unpicklable_hand_written_hfas_run_here_or_fail_clearly():
    recs = evaluate(_hand_written(), n_agents=2, seeds=1, ticks=5, progress=False)
    assert recs[0]["behavior"] == "spin" and recs[0]["yield"] == 0
    with ThreadPoolExecutor(1) as ex, pytest.raises(ValueError, match="spin"):
        evaluate(_hand_written(), n_agents=2, seeds=1, ticks=5, progress=False,
                 executor=ex)


def test_bad_requests_fail_before_any_episode(lib_dir):
    with pytest.raises(HFAError, match="'nope' is not in the library; known"):
        evaluate("nope", library=lib_dir, progress=False)
    with pytest.raises(ValueError, match="unknown parameters"):
        evaluate("random", env_kwargs={"arena": 3}, progress=False)
    with pytest.raises(ValueError, match="n_agents"):
        evaluate("random", env_kwargs={"n_agents": 3}, progress=False)
    with pytest.raises(ValueError, match="ticks"):
        evaluate("random", ticks=0, progress=False)
    with pytest.raises(GroundingError, match="not bound"):
        evaluate("go-to", library=lib_dir, progress=False)  # A needs a binding
    recs = evaluate("go-to", library=lib_dir, bind={"A": "station"}, n_agents=2,
                    seeds=1, ticks=10, progress=False, max_workers=0)
    assert recs[0]["behavior"] == "go-to"


# -------------------------------------------------------------------- records


def test_records_round_trip_through_csv_and_json(tmp_path):
    recs = evaluate(["random", "hand-coded"], **TINY, max_workers=0)
    recs[0]["note"] = None
    recs[1]["flag"] = True
    for suffix in (".csv", ".json"):
        path = save_records(recs, tmp_path / f"r{suffix}")
        back = load_records(path)
        full = [{**{"note": None, "flag": None}, **r} if suffix == ".csv" else r
                for r in recs]
        assert [{k: r.get(k) for k in full[0]} for r in back] == \
            [{k: r.get(k) for k in full[0]} for r in full]
        assert isinstance(back[0]["yield"], int)
        assert isinstance(back[0]["yield_per_agent"], float)


@pytest.mark.parametrize("name, text, message", [
    ("r.csv", "", "empty records file"),
    ("r.csv", "a,b\n1,2,3\n", "line 2: 3 cells"),
    ("r.csv", "a,a\n1,2\n", "empty or repeated"),
    ("r.json", "{not json", "invalid JSON at line 1"),
    ("r.json", '{"a": 1}', "expected a JSON list"),
    ("r.txt", "x", "unknown records format"),
])
def test_bad_records_files_name_the_file(tmp_path, name, text, message):
    path = tmp_path / name
    path.write_text(text)
    with pytest.raises(RecordsError, match=message) as err:
        load_records(path)
    assert str(path) in str(err.value)
    with pytest.raises(RecordsError, match="no such records file"):
        load_records(tmp_path / "missing.csv")


def test_summary_and_table():
    recs = [{"behavior": b, "n_agents": 10, "seed": s, "yield": y}
            for b, ys in (("a", [1, 3]), ("b", [5, 5])) for s, y in enumerate(ys)]
    rows = summarize(recs)
    assert rows[0] == {"behavior": "a", "n_agents": 10, "mean": 2.0,
                       "std": pytest.approx(np.sqrt(2)), "min": 1.0, "max": 3.0,
                       "count": 2}
    table = format_table(rows).splitlines()
    assert table[0].split() == ["behavior", "n_agents", "mean", "std", "min", "max",
                                "count"]
    assert table[2].split()[:3] == ["a", "10", "2.00"]
    with pytest.raises(RecordsError, match="no 'wall' field"):
        summarize(recs, value="wall")


def test_variants_are_never_pooled_and_layouts_may_place_agents():
    from hfa_marl.analysis import evaluate
    from hfa_marl.analysis.records import summarize
    from hfa_marl.envs.config import Layout

    recs = evaluate("hand-coded", n_agents=10, seeds=[0, 1], ticks=200,
                    env_kwargs=[{"food_per_patch": 5}, {"food_per_patch": 200}],
                    max_workers=0, progress=False)
    rows = summarize(recs)
    assert len(rows) == 2 and all(r["count"] == 2 for r in rows)
    lay = Layout(station=(50, 50), patches=((20, 20, 30), (80, 80, 30)),
                 agents={"positions": [(10, 10), (20, 30), (60, 60)]})
    recs = evaluate("hand-coded", n_agents=3, seeds=[0], ticks=50,
                    env_kwargs={"layout": lay}, max_workers=0, progress=False)
    assert len(recs) == 1


def test_csv_columns_keep_their_type(tmp_path):
    from hfa_marl.analysis.records import RecordsError, load_records, save_records

    rows = [{"behavior": "True", "code": "007", "yield": 3, "x": 0.5, "ok": True},
            {"behavior": "forage", "code": "abc", "yield": 4, "x": 1, "ok": False}]
    back = load_records(save_records(rows, tmp_path / "r.csv"))
    assert [r["behavior"] for r in back] == ["True", "forage"]
    assert [r["code"] for r in back] == ["007", "abc"]
    assert [r["yield"] for r in back] == [3, 4]
    assert [r["x"] for r in back] == [0.5, 1.0]
    assert [r["ok"] for r in back] == [True, False]
    with pytest.raises(RecordsError, match="cannot be written as JSON"):
        save_records([{"yield": float("nan")}], tmp_path / "n.json")


def test_summarize_keeps_team_sizes_apart():
    """A controller in teams of 5 and of 10 (and a plain behavior, team size 1, or a
    record from before teams) are different groups by default; one size, one group."""
    from hfa_marl.analysis.records import summarize

    recs = [
        {"behavior": "forage-recruit", "n_agents": 50, "team_size": 5, "yield": 10.0},
        {"behavior": "forage-recruit", "n_agents": 50, "team_size": 10, "yield": 20.0},
        {"behavior": "forage-recruit", "n_agents": 50, "team_size": 10, "yield": 30.0},
        {"behavior": "forage", "n_agents": 50, "yield": 7.0},
    ]
    rows = summarize(recs)
    got = {(r["behavior"], r["team_size"]): (r["mean"], r["count"]) for r in rows}
    assert got == {
        ("forage-recruit", 5): (10.0, 1),
        ("forage-recruit", 10): (25.0, 2),
        ("forage", 1): (7.0, 1),
    }
    one = summarize(recs[1:3])
    assert len(one) == 1 and "team_size" not in one[0] and one[0]["mean"] == 25.0
