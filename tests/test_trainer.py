"""The interactive trainer, driven headless: synthetic key (and mouse) events sent to
its figure on the Agg canvas, interleaved with ticks."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.backend_bases import KeyEvent, MouseEvent, key_press_handler
from PIL import Image

from hfa_marl import TrainingSession, load_library
from hfa_marl.cli import main as cli_main
from hfa_marl.envs.lessons import lesson
from hfa_marl.envs.scripted import GoTo, Harvest
from hfa_marl.envs.trainer import CONTROL_KEYS, Trainer, main
from hfa_marl.envs.world import ForagingWorld
from hfa_marl.errors import HFAError


def key(trainer: Trainer, k: str) -> None:
    """What a key press in the window does: a key_press_event on the canvas."""
    canvas = trainer.fig.canvas
    canvas.callbacks.process("key_press_event", KeyEvent("key_press_event", canvas, k))


def click(trainer: Trainer, x: float, y: float, button: int = 1) -> None:
    canvas = trainer.fig.canvas
    px, py = trainer.view.ax_world.transData.transform((x, y))
    event = MouseEvent("button_press_event", canvas, px, py, button=button)
    canvas.callbacks.process("button_press_event", event)


def drive(trainer: Trainer, person, episodes: int, limit: int = 2000) -> int:
    """A scripted person at the keys: each tick it looks at the world and presses the
    key of the state it wants when that differs from what the agent does."""
    keys = {state: k for k, state in trainer.keys.items()}
    start = trainer.session.episode
    ticks = 0
    while trainer.session.episode < start + episodes and ticks < limit:
        s = trainer.session
        row = dict(zip(trainer.world.columns, trainer.obs[0].tolist(), strict=True))
        want = person.want(row, s.current, s.child_done)
        if s.tick > 0 and want != s.current and not trainer.keyboard.pending:
            key(trainer, keys[want])
        trainer.tick()
        ticks += 1
    return ticks


@pytest.fixture
def go_to(tmp_path) -> Trainer:
    return Trainer.from_lesson(lesson("go-to"), out=tmp_path / "lib", seed=0)


@pytest.fixture(scope="module")
def shipped():
    return load_library()


def test_key_map_shows_every_state_and_control(go_to):
    assert go_to.keys == {
        "1": "rotate-left",
        "2": "rotate-right",
        "3": "forward",
        "4": "done",
    }
    text = go_to.view.keys_text.get_text()
    for k, state in go_to.keys.items():
        assert f"{k}     {state}" in text
    assert all(k in text for k in CONTROL_KEYS)
    assert go_to.mode == "demonstrating"
    assert "DEMONSTRATING" in go_to.view.mode_text.get_text()


def test_state_keys_record_examples_with_the_right_states(go_to):
    s = go_to.session
    report_before = go_to.view.report_text.get_text()
    go_to.tick()  # start costs the first tick
    key(go_to, "3")
    assert "forward" in go_to.view.status_text.get_text()  # queued, shown
    go_to.tick()
    assert s.current == "forward"
    key(go_to, "1")
    go_to.tick()
    assert s.current == "rotate-left"
    assert [(e.state, e.next, e.default) for e in s.examples] == [
        ("start", "forward", False),
        ("forward", "forward", True),
        ("forward", "rotate-left", False),
        ("rotate-left", "rotate-left", True),
    ]
    assert "state     rotate-left" in go_to.view.status_text.get_text()
    report = go_to.view.report_text.get_text()
    assert report != report_before and report == str(s.report())
    assert "4 examples" in report
    widths = [b.get_width() for b in go_to.view.bars]
    assert widths == [1, 1, 0, 2]  # start, rotate-left, rotate-right, forward


def test_pause_stops_ticking_and_n_steps(go_to):
    world, s = go_to.world, go_to.session
    go_to.tick()
    key(go_to, " ")  # the space bar, as backends name it
    assert go_to.mode == "paused" and "PAUSED" in go_to.view.mode_text.get_text()
    t = (world.t, s.tick)
    assert go_to.tick() is False and (world.t, s.tick) == t
    key(go_to, "n")
    assert (world.t, s.tick) == (t[0] + 1, t[1] + 1)
    key(go_to, "space")
    assert go_to.mode == "demonstrating" and go_to.tick() is True


def test_e_ends_the_episode_and_replaces_the_agent(go_to):
    s = go_to.session
    for _ in range(3):
        go_to.tick()
    before = go_to.world.positions[0].copy()
    key(go_to, "3")  # queued, then dropped with the episode
    key(go_to, "e")
    assert s.episode == 1 and s.tick == 0 and go_to.world.t == 0
    assert s.current == "start" and not go_to.keyboard.pending
    assert not np.allclose(go_to.world.positions[0], before)
    assert "agent re-placed" in go_to.view.message_text.get_text()
    assert len(go_to.view.trail) == 1


def test_done_ends_the_episode_by_itself(go_to):
    go_to.tick()
    key(go_to, "4")
    for _ in range(3):  # done, then start: the episode is over
        go_to.tick()
    assert go_to.session.episode == 1


def test_nothing_to_train_or_save_before_a_demonstration(go_to, tmp_path):
    key(go_to, "t")
    assert go_to.mode == "demonstrating" and "demonstrate first" in go_to.message
    key(go_to, "s")
    assert "nothing to save" in go_to.message and not (tmp_path / "lib").exists()
    key(go_to, "u")
    assert go_to.message == "nothing to undo"


def test_clicks_place_and_turn_the_agent(go_to):
    click(go_to, 30.0, 40.0)
    assert np.allclose(go_to.world.positions[0], (30.0, 40.0), atol=1e-3)
    click(go_to, 30.0, 90.0, button=3)  # face the click: straight up
    assert go_to.world.headings[0] == pytest.approx(np.pi / 2, abs=1e-4)


def test_t_trains_then_keys_correct_unlearn_and_u_undoes(go_to, tmp_path):
    """A bad press (rotate-right with A on the left), trained; while autonomous, the
    trainer corrects the HFA where it repeats the mistake: the bad example is found
    and removed (noise), and u puts it back."""
    s, world = go_to.session, go_to.world
    wp = world.waypoints[0].astype(float)
    p = np.clip(wp - np.array([20.0, 0.0]), 1, 99)
    x = np.clip(wp - np.array([0.0, 20.0]), 1, 99)  # A is straight to the left
    heading = float(np.arctan2(*(wp - p)[::-1]))
    go_to.tick()
    go_to.place(position=p, heading=heading)
    key(go_to, "3")
    go_to.tick()
    go_to.place(position=x, heading=0.0)
    key(go_to, "2")  # the mistake
    go_to.tick()
    go_to.place(position=p, heading=heading)
    key(go_to, "3")
    go_to.tick()
    bad = [e for e in s.examples if e.state == "forward" and e.next == "rotate-right"]
    assert len(bad) == 1

    key(go_to, "t")
    assert go_to.mode == "autonomous" and s.learned is not None
    assert "AUTONOMOUS" in go_to.view.mode_text.get_text()
    for _ in range(60):  # the HFA sits at x in forward; the trainer keeps saying so
        go_to.place(position=x, heading=0.0)
        key(go_to, "3")
        go_to.tick()
        if s.corrections:
            break
    assert len(s.corrections) == 1
    c = s.corrections[0]
    assert (c.state, c.wrong, c.right, c.kind) == (
        "forward",
        "rotate-right",
        "forward",
        "noise",
    )
    assert bad[0].id in {e.id for e in c.removed}
    message = go_to.view.message_text.get_text()
    assert "noise" in message and str(bad[0].id) in message
    assert "1 corrections" in go_to.view.report_text.get_text()
    assert "removed" in go_to.view.ax_counts.get_title()

    key(go_to, "u")
    assert s.removed == [] and "restored" in go_to.message
    assert bad[0].id in {e.id for e in s.examples}

    key(go_to, "d")
    assert go_to.mode == "demonstrating" and s.learned is None
    key(go_to, "s")
    assert "go-to" in load_library(tmp_path / "lib")


def test_go_to_demonstrated_at_the_keys_goes_to_its_target(go_to):
    s = go_to.session
    drive(go_to, GoTo("waypoint-1", turn_rate=go_to.world.config.turn_rate), 4)
    assert s.episode == 4 and len(s.examples) > 20
    key(go_to, "t")
    start = s.episode
    reached = 0
    for _ in range(1000):
        go_to.tick()
        if s.episode > start:  # the learned HFA signalled done
            reached += 1
            start = s.episode
            if reached == 3:
                break
    assert reached == 3
    assert s.corrections == []  # no key pressed: nothing corrected


def test_harvest_on_the_shipped_go_to_and_saved_with_it(shipped, tmp_path):
    out = tmp_path / "lib"
    t = Trainer.from_lesson(lesson("harvest", shipped), out=out, seed=0)
    assert t.keys == {"1": "go-to", "2": "load-food", "3": "done"}
    assert "go-to(A=nearest-food)" in t.view.keys_text.get_text()
    paths = set()
    ticks = 0
    while t.session.episode < 2 and ticks < 2000:
        ticks += drive(t, Harvest(t.world.config.capacity), 1, limit=1)
        paths.add(" > ".join(t.path()))
    assert {"go-to > forward", "load-food"} <= paths
    assert ("go-to", "load-food") in {(e.state, e.next) for e in t.session.examples}
    key(t, "s")
    assert sorted(load_library(out)) == ["go-to", "harvest"]
    assert load_library(out)["go-to"] == shipped["go-to"]
    assert f"saved to  {out}" in t.view.status_text.get_text()


def test_the_window_renders_to_a_real_image(go_to, tmp_path):
    go_to.tick()
    key(go_to, "3")
    for _ in range(10):
        go_to.tick()
    png = tmp_path / "trainer.png"
    go_to.fig.savefig(png)
    image = np.asarray(Image.open(png).convert("RGB"))
    assert image.shape == (760, 1280, 3)  # fits a 1280 x 800 screen
    assert image.std() > 20  # drawn, not blank


def test_q_quits(go_to):
    key(go_to, "q")
    assert not go_to.running and go_to.tick() is False
    assert go_to.press("3") == "" and not go_to.keyboard.pending


def test_a_trainer_on_a_world_with_setup_and_idle_others(tmp_path):
    world = ForagingWorld(n_agents=3, n_food_patches=2, n_waypoints=1)
    session = TrainingSession(
        "go-to",
        ["rotate-left", "forward"],
        ["distance-to(A)", "angle-to(A)"],
        parameters=["A"],
    )
    placed = []

    def setup(w: ForagingWorld) -> None:
        w.place(0, position=(50.0, 50.0))
        placed.append(w.t)

    t = Trainer(
        session,
        world,
        out=tmp_path,
        bind={"A": "station"},
        setup=setup,
        seed=5,
        max_ticks=4,
    )
    assert session.binding == {"A": "station"} and placed == [0]
    others = world.positions[1:].copy()
    t.tick()
    key(t, "2")
    t.tick()
    assert np.allclose(world.positions[1:], others)  # the other agents idle
    assert world.positions[0][0] != 50.0 or world.positions[0][1] != 50.0
    t.tick()
    t.tick()  # max_ticks: the next situation
    assert session.episode == 1 and placed == [0, 0]
    with pytest.raises(HFAError, match="world or episodes"):
        Trainer(session, out=tmp_path)


# ------------------------------------------------------------------------ main


def test_main_headless_runs_a_script_saves_and_resumes(tmp_path, capsys):
    out = tmp_path / "lib"
    snap = tmp_path / "snap.png"
    script = ["", "3", "", "1", "", "3", "s"]
    assert main("go-to", out=out, show=False, script=script, snapshot=snap) == 0
    assert "go-to" in load_library(out)
    assert Image.open(snap).size == (1280, 760)
    log = out / "logs" / "interactive" / "go-to.jsonl"
    assert log.exists()
    line = capsys.readouterr().out.strip().splitlines()[-1]
    assert line.startswith("go-to: 6 examples") and f"saved to {out}" in line
    # a second run resumes from the log
    t = Trainer.from_lesson(
        lesson("go-to", log_dir=out / "logs" / "interactive"), out=out
    )
    assert len(t.session.examples) == 6 and "resumed 6 examples" in t.message


def test_without_a_display_the_command_says_so_in_one_line(
    tmp_path, capsys, monkeypatch
):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(HFAError, match="needs a display"):
        main("go-to", out=tmp_path)
    out = tmp_path / "lib"
    code = cli_main(["train", "go-to", "--out", str(out), "--interactive"])
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2 and len(lines) == 1
    assert lines[0].startswith("hfa-marl: error: ") and "needs a display" in lines[0]
    assert not out.exists()  # nothing written
    code = cli_main(["train", "fly", "--out", str(out), "--interactive"])
    assert code == 2 and "no lesson for 'fly'" in capsys.readouterr().err


def test_lessons_need_their_children(tmp_path):
    with pytest.raises(HFAError, match="lacks go-to"):
        lesson("harvest", {})
    (tmp_path / "empty").mkdir()
    with pytest.raises(HFAError, match="lacks harvest, deposit"):
        main("forage", out=tmp_path / "o", show=False, library=tmp_path / "empty")
    with pytest.raises(HFAError, match="no such library folder"):
        main("harvest", out=tmp_path / "o", show=False, library=tmp_path / "nope")


def test_the_window_path_blits_the_moving_parts_and_closes(tmp_path):
    """show=True on Agg: the pyplot figure, matplotlib's own key bindings removed,
    the blitted redraw, run() and quit, all without a display."""
    import matplotlib.pyplot as plt

    t = Trainer.from_lesson(lesson("go-to"), out=tmp_path, show=True)
    canvas = t.fig.canvas
    handlers = [ref() for ref in canvas.callbacks.callbacks["key_press_event"].values()]
    assert key_press_handler not in handlers  # s would open a save dialog, q close
    assert t._on_key in handlers
    assert t.view.background is not None  # the first draw saved the background
    bg = t.view.background
    t.tick()
    assert t.view.background is bg  # nothing but the agent moved: blitted
    key(t, "3")
    assert t.view.background is not bg  # a panel changed: drawn in full
    png = t.snapshot(tmp_path / "window.png")
    image = np.asarray(Image.open(png).convert("RGB")).astype(int)
    x, y = t.view.ax_world.transData.transform(t.world.positions[0])
    px, py = round(x), round(image.shape[0] - y)
    assert image[py - 2 : py + 3, px - 2 : px + 3].mean() < 100  # the agent is drawn
    t.run()  # Agg cannot show: returns at once, and quits
    assert not t.running and not plt.fignum_exists(t.fig.number)


# ------------------------------------------------------- the group in the trainer


def shift_click(trainer: Trainer, x: float, y: float) -> None:
    canvas = trainer.fig.canvas
    px, py = trainer.view.ax_world.transData.transform((x, y))
    event = MouseEvent("button_press_event", canvas, px, py, button=1, key="shift")
    canvas.callbacks.process("button_press_event", event)


@pytest.fixture
def group(tmp_path) -> Trainer:
    return Trainer.from_lesson(lesson("disperse"), out=tmp_path / "lib", seed=0)


def test_a_click_on_an_agent_demonstrates_it_and_shift_click_places(group):
    s, world = group.session, group.world
    assert world.n_agents > 1 and group.agent == 0
    for k in "13":
        key(group, k)
        group.tick()
    t, episode = world.t, s.episode
    x, y = map(float, world.positions[3])
    click(group, x + 0.05, y)
    assert group.agent == 3 and s.agent == 3 and group.demo.agent == 3
    assert world.t == t and s.episode == episode + 1  # the world went on
    assert "agent     3 of" in group.view.status_text.get_text()
    assert "demonstrating agent 3" in group.message
    group.tick()
    assert group.view.trail[0] == tuple(map(float, (x, y)))  # a fresh trail
    # shift+click on another agent places the demonstrated one there instead
    ox, oy = map(float, world.positions[5])
    shift_click(group, ox, oy + 0.2)
    assert group.agent == 3
    assert np.allclose(world.positions[3], (ox, oy + 0.2), atol=1e-4)
    # a click on empty ground places it too
    click(group, 1.0, 1.0)
    assert group.agent == 3 and np.allclose(world.positions[3], (1.0, 1.0))
    # the next episode keeps demonstrating the agent picked
    key(group, "e")
    assert s.agent == 3


def test_o_cycles_the_others_and_the_panel_shows_it(group):
    s, world = group.session, group.world
    assert s.others == "learned"  # the lesson's own
    assert "others learned" in group.view.status_text.get_text()
    key(group, "o")  # learned -> none
    assert s.others is None and group.others is None
    assert "others none (idle)" in group.view.status_text.get_text()
    before = world.positions[1:].copy()
    key(group, "3")
    for _ in range(3):
        group.tick()
    assert np.allclose(world.positions[1:], before)  # they idle
    key(group, "o")  # none -> mirror: they do what agent 0 does
    assert s.others == "mirror" and "others mirror" in group.view.status_text.get_text()
    before = world.positions[1:].copy()
    group.tick()  # the new episode's start
    key(group, "3")
    for _ in range(3):
        group.tick()
    assert not np.allclose(world.positions[1:], before)
    key(group, "o")
    assert s.others == "learned" and "mirror until t trains" in group.message
    key(group, "e")  # the mode carries over to the next episodes
    assert s.others == "learned"
    assert "o" in CONTROL_KEYS and "o" not in group.keys


def test_bodies_and_the_sight_disk_are_drawn(tmp_path):
    from matplotlib.collections import EllipseCollection

    world = ForagingWorld(n_agents=12, agent_radius=1.5, sight_range=15.0,
                          sense_agents=True)
    session = TrainingSession("g", ["rotate-left", "forward"],
                              ["distance-to(nearest-agent)"])
    t = Trainer(session, world, out=tmp_path, others="mirror")
    dots = t.view.drawing._dots
    assert isinstance(dots, EllipseCollection)
    assert t.view._sight.get_visible() and t.view._sight.get_radius() == 15.0
    key(t, "2")
    t.tick()
    t.tick()
    assert np.allclose(dots.get_offsets(), world.positions)
    assert np.allclose(t.view._sight.center, world.positions[0])
    png = t.snapshot(tmp_path / "bodies.png")
    assert Image.open(png).size == (1280, 760)
    # without bodies or sight: the usual dots, no disk
    plain = Trainer(TrainingSession("p", ["forward"], ["range-ahead"]),
                    ForagingWorld(n_agents=3), out=tmp_path)
    assert not isinstance(plain.view.drawing._dots, EllipseCollection)
    assert not plain.view._sight.get_visible()


_WINDOW_SCRIPT = r"""
import json, sys
import matplotlib
matplotlib.use("TkAgg")
from hfa_marl.envs.lessons import lesson
from hfa_marl.envs.trainer import Trainer

t = Trainer.from_lesson(lesson("disperse"), out=sys.argv[1], seed=0, show=True,
                        interval=20)
window = t.fig.canvas.manager.window
widget = t.fig.canvas.get_tk_widget()
seen = {}
keys = ["1", "3", "o", "o", "space", "n", "space", "q"]

def press(i=0):
    if i == len(keys) - 1:
        window.update_idletasks()
        seen["size"] = [window.winfo_width(), window.winfo_height()]
        seen["canvas"] = [widget.winfo_width(), widget.winfo_height()]
        seen["dpi"] = t.fig.dpi
        seen["others"] = t.session.others
        seen["ticks"] = t.session.tick
    widget.focus_force()
    widget.event_generate(f"<KeyPress-{keys[i]}>", when="tail")
    if i + 1 < len(keys):
        window.after(150, press, i + 1)

window.after(500, press)
t.run()
seen["running"] = t.running
print(json.dumps(seen))
"""


def test_the_trainer_in_a_real_window(tmp_path):
    """Once in a real X window (Xvfb, TkAgg): keys pressed through Tk reach the
    trainer, o cycles the others, q closes it; the window fits 1280 x 800."""
    import json
    import os
    import shutil
    import subprocess
    import sys
    import time

    xvfb = shutil.which("Xvfb")
    if xvfb is None:
        pytest.skip("no Xvfb (apt-get install -y xvfb)")
    try:
        import tkinter  # noqa: F401
    except ImportError:
        pytest.skip("no tkinter: no interactive matplotlib backend to try")
    display = f":{90 + os.getpid() % 100}"
    server = subprocess.Popen([xvfb, display, "-screen", "0", "1280x800x24",
                               "-nolisten", "tcp"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        sock = f"/tmp/.X11-unix/X{display[1:]}"
        for _ in range(100):
            if os.path.exists(sock):
                break
            time.sleep(0.05)
        else:
            pytest.skip("Xvfb did not start")
        env = {**os.environ, "DISPLAY": display, "MPLBACKEND": "TkAgg"}
        run = subprocess.run([sys.executable, "-c", _WINDOW_SCRIPT, str(tmp_path)],
                             env=env, capture_output=True, text=True, timeout=120)
        assert run.returncode == 0, run.stderr[-2000:]
        seen = json.loads(run.stdout.strip().splitlines()[-1])
    finally:
        server.terminate()
        server.wait(timeout=10)
    assert seen["running"] is False  # q closed it
    assert seen["others"] == "mirror"  # learned -> none -> mirror
    assert seen["ticks"] > 0
    width, height = seen["size"]
    assert width <= 1280 and height <= 800, seen


def test_a_controller_is_taught_at_the_keys_while_its_team_runs(tmp_path):
    """A controller lesson (forage-recruit on a Team world): the state keys are the
    team's commands, the team's world is drawn with the team highlighted."""
    from hfa_marl.envs import trainer as tr

    snap = tmp_path / "team.png"
    assert tr.main("forage-recruit", out=tmp_path / "lib", show=False,
                   script=["1", "n", "n", "2", "n", "n"], snapshot=snap) == 0
    log = tmp_path / "lib" / "logs" / "interactive" / "forage-recruit.jsonl"
    s = TrainingSession.resume(log, library=load_library())
    assert [(e.state, e.next) for e in s.examples if not e.default] == [
        ("start", "explore"), ("explore", "harvest-at__A__team-food")]
    assert snap.stat().st_size > 0
