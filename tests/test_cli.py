"""The ``hfa-marl`` command on tiny budgets: every subcommand, and every error as one
line with exit status 2."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from PIL import Image

from hfa_marl import load_library
from hfa_marl.cli import main

COMMANDS = ("demo", "train", "run", "eval", "plot", "show", "library")


@pytest.fixture(scope="module")
def lib_dir(tmp_path_factory) -> Path:
    from hfa_marl.envs.lessons import train_forage_hierarchy

    path = tmp_path_factory.mktemp("lib")
    train_forage_hierarchy(0).save(path)
    return path


def one_error_line(capsys, code: int, *needles: str) -> str:
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2
    assert len(lines) == 1, err
    assert lines[0].startswith("hfa-marl: error: ")
    assert "Traceback" not in err
    for needle in needles:
        assert needle in lines[0]
    return lines[0]


# ------------------------------------------------------------------------ help


def test_help_has_usage_examples(capsys):
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    assert "examples:" in out and all(c in out for c in COMMANDS)
    for command in COMMANDS:
        assert main([command, "--help"]) == 0
        out = capsys.readouterr().out
        assert "examples:" in out and f"hfa-marl {command}" in out


def test_usage_errors_exit_2(capsys):
    assert main([]) == 2
    assert main(["run", "forage", "--agents", "0"]) == 2
    assert "expected an integer >= 1" in capsys.readouterr().err
    assert main(["frobnicate"]) == 2


# --------------------------------------------------------------------- library


def test_library_list_and_validate(lib_dir, capsys):
    assert main(["library", "list", str(lib_dir)]) == 0
    out = capsys.readouterr().out
    assert "4 behaviors" in out and "go-to(A)" in out and "forage" in out
    assert main(["library", "validate", str(lib_dir)]) == 0
    out = capsys.readouterr().out
    assert "all valid" in out and "(with A=station)" in out


def test_validate_reports_behaviors_that_do_not_ground(tmp_path, capsys):
    from hfa_marl import Library, hand_written

    bad = hand_written("sniff", [("go", "forward")], [("smell(A)", "continuous")],
                       {"start": "go"}, parameters=["A"])
    Library([bad]).save(tmp_path)
    assert main(["library", "validate", str(tmp_path)]) == 1
    out = capsys.readouterr().out
    assert "problem  sniff:" in out and "smell(station)" in out


def test_missing_and_broken_libraries_are_one_line(tmp_path, capsys):
    one_error_line(capsys, main(["library", "list", str(tmp_path / "nope")]),
                   "no such library folder")
    (tmp_path / "bad.json").write_text("{")
    one_error_line(capsys, main(["library", "validate", str(tmp_path)]),
                   "bad.json", "invalid JSON")


# `library build --out` is exercised by tests/test_training.py, which regenerates the
# shipped library through this command and compares it with the committed files.


def test_library_build_needs_a_destination(capsys):
    one_error_line(capsys, main(["library", "build", "-q"]), "--out", "--shipped")
    assert main(["library", "build", "--out", "x", "--shipped", "-q"]) == 2
    assert "not allowed with" in capsys.readouterr().err


# ------------------------------------------------------------------ show, train


def test_show_text_dot_and_png(lib_dir, tmp_path, capsys):
    assert main(["show", "forage", "--library", str(lib_dir)]) == 0
    out = capsys.readouterr().out
    assert out.startswith("HFA forage") and "HFA go-to(A)" in out
    assert main(["show", "go-to", "--library", str(lib_dir), "--dot"]) == 0
    out = capsys.readouterr().out
    assert out.startswith('digraph "go-to" {')
    png = tmp_path / "d" / "forage.png"
    assert main(["show", "forage", "--library", str(lib_dir), "--png", str(png)]) == 0
    assert Image.open(png).size[0] > 500


def test_unknown_behavior_is_one_line(lib_dir, capsys):
    line = one_error_line(capsys, main(["show", "forrage", "--library", str(lib_dir)]),
                          "'forrage'")
    assert "known: ['deposit', 'forage', 'go-to', 'harvest']" in line
    one_error_line(capsys, main(["run", "forrage", "--library", str(lib_dir)]),
                   "'forrage'")


def test_train_writes_the_behavior_and_its_children(tmp_path, capsys):
    out = tmp_path / "mylib"
    assert main(["train", "harvest", "--out", str(out), "-q"]) == 0
    assert sorted(load_library(out)) == ["go-to", "harvest"]
    assert (out / "logs" / "harvest.jsonl").exists()
    assert "trained harvest" in capsys.readouterr().out


# ------------------------------------------------------------- run, eval, plot


def test_run_prints_the_yield_and_writes_a_gif_and_frames(lib_dir, tmp_path, capsys):
    gif, frames = tmp_path / "run.gif", tmp_path / "frames"
    code = main(["run", "forage", "--library", str(lib_dir), "--agents", "5",
                 "--ticks", "40", "--gif", str(gif), "--frames", str(frames),
                 "--frame-every", "20", "-q"])
    assert code == 0
    out = capsys.readouterr().out
    assert "forage on 5 agents, 40 ticks, seed 0: yield" in out
    assert Image.open(gif).format == "GIF"
    assert sorted(p.name for p in frames.iterdir()) == [
        "frame-0000.png", "frame-0001.png", "frame-0002.png"]
    assert main(["run", "hand-coded", "--agents", "3", "--ticks", "30",
                 "--env", "arena_size=50", "-q"]) == 0
    one_error_line(capsys, main(["run", "random", "--env", "arena=5", "-q"]),
                   "unknown parameters")
    one_error_line(capsys, main(["run", "go-to", "--library", str(lib_dir), "-q"]),
                   "not bound")


def test_eval_then_plot(lib_dir, tmp_path, capsys):
    csv = tmp_path / "records.csv"
    code = main(["eval", "forage", "hand-coded", "random", "--library", str(lib_dir),
                 "--agents", "2", "4", "--seeds", "2", "--ticks", "30", "--out",
                 str(csv), "--workers", "0", "-q"])
    assert code == 0
    out = capsys.readouterr().out
    assert "wrote 12 records" in out and "hand-coded" in out
    png = tmp_path / "yield.png"
    assert main(["plot", str(csv), "--out", str(png)]) == 0
    assert Image.open(png).size[0] > 300
    js = tmp_path / "records.json"
    assert main(["eval", "random", "--ticks", "10", "--seeds", "1", "--out", str(js),
                 "--workers", "0", "-q"]) == 0
    assert json.loads(js.read_text())[0]["behavior"] == "random"


def test_eval_on_a_local_dask_cluster(tmp_path, capsys):
    dask = pytest.importorskip("dask")
    pytest.importorskip("dask.distributed")
    out = tmp_path / "r.csv"
    with dask.config.set({"temporary-directory": str(tmp_path)}):
        code = main(["eval", "hand-coded", "--ticks", "10", "--seeds", "2", "--out",
                     str(out), "--dask", "local", "--workers", "1", "-q"])
    assert code == 0
    assert "wrote 2 records" in capsys.readouterr().out


def test_bad_records_and_outputs_are_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("a,b\n1\n")
    one_error_line(capsys, main(["plot", str(bad), "--out", str(tmp_path / "x.png")]),
                   str(bad), "line 2")
    one_error_line(capsys, main(["plot", str(tmp_path / "none.csv"), "--out",
                                 str(tmp_path / "x.png")]), "no such records file")
    one_error_line(capsys, main(["eval", "random", "--out", str(tmp_path / "r.txt")]),
                   ".csv or .json")


# ------------------------------------------------------------------------ demo


@pytest.mark.slow
def test_demo_on_tiny_settings(tmp_path, capsys):
    out = tmp_path / "demo"
    code = main(["demo", "--out", str(out), "--quick", "--agents", "6", "--seeds", "1",
                 "--ticks", "60", "--workers", "0", "-q"])
    assert code == 0
    printed = capsys.readouterr().out
    for step in ("[1/4]", "[2/4]", "[3/4]", "[4/4]", "vs hand-coded"):
        assert step in printed
    assert sorted(load_library(out / "library")) == ["deposit", "forage", "go-to",
                                                     "harvest"]
    for name in ("yield.png", "states.png", "states-go-to.png", "snapshot.png",
                 "heatmap.png"):
        img = Image.open(out / name)
        assert img.format == "PNG" and img.size[0] >= 300
    assert Image.open(out / "run.gif").format == "GIF"
    records = (out / "records.csv").read_text().splitlines()
    assert len(records) == 1 + 3 * 2  # three behaviors, agent counts 1 and 6


@pytest.mark.slow
def test_the_demo_evaluates_a_team_controller_beside_forage(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--quick", "--agents", "6", "--seeds",
                 "1", "--ticks", "60", "--workers", "0", "-q", "--no-gif",
                 "--team-size", "3"]) == 0
    assert "forage-team" in capsys.readouterr().out
    assert "forage-team" in load_library(out / "library")
    rows = [r.split(",") for r in (out / "records.csv").read_text().splitlines()]
    col = rows[0].index("team_size")
    sizes = {(r[0], r[1]): r[col] for r in rows[1:]}
    assert sizes[("forage-team", "6")] == "3" and sizes[("forage", "6")] == "1"


def test_run_a_team_controller_and_a_layout_that_places_agents(capsys):
    assert main(["run", "forage-team", "--agents", "6", "--ticks", "60", "-q"]) == 0
    assert "forage-team on 6 agents" in capsys.readouterr().out
    layout = ('layout={"station":[50,50],"patches":[[20,20,30]],'
              '"agents":{"positions":[[10,10],[30,30]]}}')
    assert main(["run", "hand-coded", "--agents", "2", "--ticks", "10", "-q",
                 "--env", layout]) == 0
    code = main(["run", "hand-coded", "--agents", "3", "--ticks", "10", "-q",
                 "--env", layout])
    one_error_line(capsys, code, "places 2 agents but n_agents=3")


def test_plot_of_records_with_an_empty_yield_is_one_line(tmp_path, capsys):
    bad = tmp_path / "e.csv"
    bad.write_text("behavior,n_agents,seed,yield\nforage,10,0,5\nforage,10,1,\n")
    code = main(["plot", str(bad), "--out", str(tmp_path / "e.png")])
    one_error_line(capsys, code, "must be a number")
