"""Faults on purpose: SIGKILLs in the middle of saves, two writers at once, hostile
files and bad values. Each asserts the outcome: the old library or the new one
(never a mix), or one error that names the thing.

The kill loops fork this process (no interpreter start-up per kill), so a few
hundred kills take a few seconds. The counts they print are the README's
"Reliability" figures (``pytest tests/test_faults.py -s``).
"""

from __future__ import annotations

import json
import os
import random
import signal
import time
from collections import Counter
from pathlib import Path

import pytest

from hfa_marl import Library, load_library
from hfa_marl.errors import LibraryError
from hfa_marl.library import MANIFEST
from hfa_marl.model import State, hand_written

pytestmark = pytest.mark.skipif(not hasattr(os, "fork"), reason="needs os.fork")


# ------------------------------------------------------------------ helpers


def version(v: int, n_extra: int = 3) -> Library:
    """A small hierarchy whose every behavior differs between versions: go-to,
    harvest and deposit on go-to, forage on both, and a few flat ones."""
    desc = f"version {v}"
    g = hand_written("go-to", [("fwd", "forward"), ("left", "rotate-left")],
                     [("x", "continuous")], {"start": "fwd", "fwd": "left"},
                     parameters=["A"], description=desc)
    h = hand_written("harvest", [State("go", g, {"A": "nearest-food"}),
                                 ("load", "load-food"), ("done", "done")],
                     [], {"start": "go", "go": "load", "load": "done"},
                     description=desc)
    d = hand_written("deposit", [State("go", g, {"A": "station"}),
                                 ("unload", "unload-food"), ("done", "done")],
                     [], {"start": "go", "go": "unload", "unload": "done"},
                     description=desc)
    f = hand_written("forage", [("h", h), ("d", d)], [], {"start": "h", "h": "d"},
                     description=desc)
    extra = [hand_written(f"flat-{k}", [("fwd", "forward")], [], {"start": "fwd"},
                          description=desc + "x" * 2000) for k in range(n_extra)]
    return Library([f, *extra])


def same(a: Library, b: Library) -> bool:
    return sorted(a) == sorted(b) and all(a[n] == b[n] for n in a)


def fork(fn) -> int:
    """Run ``fn`` in a forked child; its exit status is 0, or 1 if it raised, or
    the code it passed to SystemExit."""
    pid = os.fork()
    if pid == 0:  # pragma: no cover - the child
        code = 0
        try:
            _private_tqdm_lock()
            fn()
        except SystemExit as e:
            code = int(e.code or 0)
        except BaseException:
            import traceback

            traceback.print_exc()
            code = 1
        os._exit(code)
    return pid


def wait(pid: int, timeout: float = 60) -> int:
    """The exit status of ``pid``; a child still running after ``timeout`` seconds
    (a fork of a process with threads can deadlock) is killed and fails the test."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            return status
        time.sleep(0.005)
    kill(pid)
    pytest.fail(f"child {pid} hung")


def _private_tqdm_lock() -> None:
    """tqdm's lock holds a multiprocessing semaphore, which a fork shares with the
    parent: a child killed while holding it (progress bars take it even when
    disabled) would leave the parent's next bar waiting forever. A forked child
    gets a lock of its own. (Separate processes, as in real use, never share it.)"""
    import sys
    import threading

    for name in ("tqdm.std", "tqdm.auto"):  # only if loaded: no imports here
        module = sys.modules.get(name)
        if module is not None:
            module.tqdm.set_lock(threading.RLock())


def kill(pid: int) -> int:
    try:
        os.kill(pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    return os.waitpid(pid, 0)[1]


def leftovers(folder: Path) -> int:
    return sum(1 for p in folder.iterdir()
               if p.name.startswith(".") and p.name != ".library.lock")


def phase(folder: Path) -> str:
    """Where in a save a kill landed, judged from what it left."""
    names = [p.name for p in folder.iterdir()]
    staged = [n.split(".")[1:3] for n in names
              if n.startswith(".") and n.endswith(".json")]
    if not staged:
        return ("killed while writing a temporary" if leftovers(folder)
                else "killed between saves (or before staging)")
    m = json.loads((folder / MANIFEST).read_text())["behaviors"]
    if any(m.get(n, {}).get("sha256", "")[:16] == h for n, h in staged):
        return "killed after the commit, before the renames"
    return "killed after staging, before the commit"


def timed(fn) -> float:
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


def outcome(folder: Path, choices: dict[str, Library]) -> str:
    lib = load_library(folder)
    for name, want in choices.items():
        if same(lib, want):
            return name
    return "mixed"


COUNTS: dict[str, Counter] = {}


def report(what: str, counts: Counter) -> None:
    COUNTS[what] = counts
    print(f"\n{what}: {dict(counts)}")


# ------------------------------------------------------- kills during saves


@pytest.fixture
def no_fsync(monkeypatch):
    """A SIGKILL does not lose what the kernel already holds, so fsync plays no part
    in these kills (it does in a power cut); without it saves are many times faster
    and the loops hit many more points in a save in the same time."""
    monkeypatch.setattr(os, "fsync", lambda fd: None)


def test_kills_during_saves_leave_the_old_or_the_new_library(tmp_path, no_fsync):
    A, B = version(1), version(2)
    folder = tmp_path / "lib"
    A.save(folder)
    per_save = timed(lambda: B.save(folder)) + 1e-4
    rng = random.Random(0)
    counts: Counter = Counter()
    windows = ("killed after staging, before the commit",
               "killed after the commit, before the renames")
    i = 0
    # 300 kills, more if either window of a save was not hit yet (a loaded machine)
    while i < 300 or (i < 1500 and not all(counts[w] for w in windows)):
        i += 1

        def saves() -> None:  # back to back, so a kill lands mid-save
            for k in range(10_000):
                (A if k % 2 else B).save(folder)

        pid = fork(saves)
        time.sleep(rng.uniform(0, 4 * per_save) + (i % 4) * 1e-4)
        status = kill(pid)
        assert os.WIFSIGNALED(status), "the saving child died by itself"
        counts["kills"] += 1
        counts[phase(folder)] += 1
        counts[outcome(folder, {"old or new: A": A, "old or new: B": B})] += 1
    report("kills during Library.save", counts)
    assert counts["mixed"] == 0
    assert all(counts[w] for w in windows), "the kills missed a window of a save"
    assert leftovers(folder) == 0  # the loads tidied up what the kills left


def test_kills_while_saving_into_an_empty_folder(tmp_path, no_fsync):
    B = version(2)
    # how long a forked child takes to save, from the fork: kills spread over it
    whole = timed(lambda: wait(fork(lambda: B.save(tmp_path / "probe"))))
    rng = random.Random(1)
    counts: Counter = Counter()
    for i in range(100):
        folder = tmp_path / f"empty-{i}"
        folder.mkdir()
        pid = fork(lambda folder=folder: B.save(folder))
        time.sleep(rng.uniform(0, 1.1 * whole))
        kill(pid)
        counts["kills"] += 1
        counts[phase(folder) if (folder / MANIFEST).exists() or leftovers(folder)
               == 0 else "killed before the commit"] += 1
        counts[outcome(folder, {"old (empty)": Library(), "new": B})] += 1
    report("kills while saving into an empty folder", counts)
    assert counts["mixed"] == 0
    assert counts["old (empty)"] and counts["new"]


def test_kills_during_library_build(tmp_path, no_fsync, monkeypatch, capsys):
    """``hfa-marl library build --out DIR``, its trainer swapped for a fast one
    (the real one takes minutes; what is under test is how the CLI saves)."""
    import hfa_marl.envs.build
    from hfa_marl.cli import main

    def fast_build(seed, out, *, progress=None):
        lib = version(seed)
        lib.save(out)
        return lib

    folder = tmp_path / "built"
    A, B = version(1), version(2)
    A.save(folder)
    monkeypatch.setattr(hfa_marl.envs.build, "build_library", fast_build)
    argv = ["library", "build", "--out", str(folder), "-q", "--seed"]
    main([*argv, "1"])  # warm up, then time two builds
    per_build = timed(lambda: main([*argv, "2"])) + timed(lambda: main([*argv, "1"]))
    capsys.readouterr()
    rng = random.Random(3)
    counts: Counter = Counter()
    for _ in range(60):
        def builds() -> None:
            for k in range(10_000):
                assert main([*argv, str(2 - k % 2)]) == 0

        pid = fork(builds)
        time.sleep(rng.uniform(0.002, 0.002 + 3 * per_build))
        assert os.WIFSIGNALED(kill(pid)), "the building child died by itself"
        counts["kills"] += 1
        counts[phase(folder)] += 1
        counts[outcome(folder, {"old or new: A": A, "old or new: B": B})] += 1
    report("kills during `hfa-marl library build`", counts)
    assert counts["mixed"] == 0


def test_two_writers_at_once_and_readers_racing_them(tmp_path, no_fsync):
    A, B = version(1), version(2)
    counts: Counter = Counter()
    for i in range(30):
        folder = tmp_path / f"pair-{i}"
        version(0).save(folder)
        pids = [fork(lambda lib=lib, folder=folder: [lib.save(folder)
                                                   for _ in range(3)])
                for lib in (A, B)]
        status: dict[int, int] = {}
        deadline = time.monotonic() + 60
        while len(status) < len(pids):
            counts["reads while writing: " + outcome(
                folder, {"v0": version(0), "A": A, "B": B})] += 1
            for p in pids:
                if p not in status:
                    done, st = os.waitpid(p, os.WNOHANG)
                    if done:
                        status[p] = st
            if time.monotonic() > deadline:
                for p in pids:
                    if p not in status:
                        kill(p)
                pytest.fail("a writer hung")
        assert all(os.WIFEXITED(st) and os.WEXITSTATUS(st) == 0
                   for st in status.values()), "a writer failed"
        counts["pairs"] += 1
        counts["final: " + outcome(folder, {"A": A, "B": B})] += 1
        assert leftovers(folder) == 0
    report("two writers at once", counts)
    assert not any("mixed" in k for k in counts)


# ------------------------------------------------------------ pins, manifest


def test_a_child_replaced_behind_its_parents_back_fails_to_load(tmp_path):
    A, B = version(1), version(2)
    folder = tmp_path / "lib"
    A.save(folder)
    # what `hfa-marl train go-to --out EXISTING` did: replace go-to.json only
    (folder / "go-to.json").write_bytes((tmp_path / "b").mkdir() or
                                        B.save(tmp_path / "b").joinpath(
                                            "go-to.json").read_bytes())
    with pytest.raises(LibraryError) as err:
        load_library(folder)
    msg = str(err.value)
    assert "go-to.json" in msg and "deposit, harvest" in msg


def test_a_save_of_a_child_alone_is_refused_naming_the_dependents(tmp_path):
    from hfa_marl.library import DependentsError

    A, B = version(1), version(2)
    folder = tmp_path / "lib"
    A.save(folder)
    before = {p.name: p.read_bytes() for p in folder.iterdir()}
    with pytest.raises(DependentsError) as err:
        Library([B["go-to"]]).save(folder)
    assert set(err.value.dependents) == {"harvest", "deposit", "forage"}
    assert "'go-to'" in str(err.value) and "harvest" in str(err.value)
    assert {p.name: p.read_bytes() for p in folder.iterdir()} == before
    # saved together with its dependents: fine
    Library([B["forage"]]).save(folder)
    lib = load_library(folder)
    assert lib["go-to"] == B["go-to"] and lib["flat-0"] == A["flat-0"]


def test_train_a_child_into_a_folder_of_its_parents(tmp_path, monkeypatch, capsys):
    """`hfa-marl train go-to --out EXISTING` (the trainer swapped for a fast one
    that trains the whole forage family, as the real one does)."""
    import hfa_marl.envs.lessons
    from hfa_marl.cli import main

    monkeypatch.setattr(hfa_marl.envs.lessons, "train_forage_hierarchy",
                        lambda seed, **kw: version(seed))
    folder = tmp_path / "lib"
    version(1).save(folder)
    before = {p.name: p.read_bytes() for p in folder.iterdir()}
    argv = ["train", "go-to", "--out", str(folder), "--seed", "2", "-q"]
    one_line(capsys, main(argv), "deposit, forage, harvest", "--with-dependents",
             "'go-to'")
    after = {p.name: p.read_bytes() for p in folder.iterdir() if p.name != "logs"}
    assert after == before  # refused: nothing saved
    assert main([*argv, "--with-dependents"]) == 0
    assert "saved go-to, deposit, harvest, forage" in capsys.readouterr().out
    lib = load_library(folder)
    assert all(lib[n] == version(2)[n] for n in ("go-to", "harvest", "forage"))
    assert lib["flat-0"] == version(1)["flat-0"]  # not built on go-to: kept


def test_pins_that_disagree_fail_naming_parent_and_child(tmp_path):
    folder = tmp_path / "lib"
    version(1).save(folder)
    m = json.loads((folder / MANIFEST).read_text())
    m["behaviors"]["harvest"]["children"]["go-to"] = "0" * 64
    (folder / MANIFEST).write_text(json.dumps(m))
    with pytest.raises(LibraryError, match=r"behaviors\.harvest\.children\.go-to: "
                       r"'harvest' was built on a different 'go-to'"):
        load_library(folder)


def test_a_folder_without_a_manifest_still_loads_and_gains_one(tmp_path):
    folder = tmp_path / "lib"
    A = version(1)
    A.save(folder)
    (folder / MANIFEST).unlink()
    assert same(load_library(folder), A)
    Library([A["flat-0"]]).save(folder)
    assert (folder / MANIFEST).exists() and same(load_library(folder), A)


def test_the_shipped_library_loads():
    assert "forage" in load_library()


# ----------------------------------------------------------- the session log


def log_session(log: Path):
    from hfa_marl import TrainingSession

    return TrainingSession("t", ["forward", "rotate-left"],
                           [("food-below-me", "continuous")], log=log)


def test_kills_while_a_session_logs_lose_nothing_but_the_last_line(tmp_path):
    from hfa_marl import TrainingSession

    log = tmp_path / "t.jsonl"
    log_session(log).close()
    rng = random.Random(2)
    counts: Counter = Counter()
    made = 0
    for _ in range(40):
        def demonstrate() -> None:
            s = TrainingSession.resume(log)
            r = random.Random(os.getpid())
            while True:
                s.record("forward", [r.random()], "rotate-left")
                if r.random() < 0.3:
                    time.sleep(r.uniform(0, 0.002))

        pid = fork(demonstrate)
        time.sleep(rng.uniform(0.01, 0.03))
        kill(pid)
        counts["kills"] += 1
        torn = not log.read_bytes().endswith(b"\n")
        counts["killed mid-line (torn last line)"] += torn
        s = TrainingSession.resume(log)
        ids = [e.id for e in s.examples]
        assert ids == list(range(len(ids))), "ids repeated or lost"
        assert len(ids) >= made
        made = len(ids)
        s.close()
    report("kills while a session logs", counts | Counter(examples=made))
    assert made > 40


def test_a_second_live_writer_on_a_log_is_refused_naming_the_file(tmp_path):
    from hfa_marl import TrainingSession
    from hfa_marl.errors import ValidationError

    log = tmp_path / "t.jsonl"
    first = log_session(log)
    first.record("forward", [0.1], "rotate-left")
    second = TrainingSession.resume(log)  # reading is fine
    with pytest.raises(ValidationError, match=r"t\.jsonl: the log is in use by "
                       r"another training session.*close\(\)"):
        second.record("forward", [0.2], "rotate-left")
    first.record("forward", [0.3], "rotate-left")  # the first goes on
    first.close()
    # the second read the log before the first's last record: it must resume again
    with pytest.raises(ValidationError, match="changed since this session read it"):
        second.record("forward", [0.2], "rotate-left")
    third = TrainingSession.resume(log)
    third.record("forward", [0.4], "rotate-left")
    assert [e.id for e in third.examples] == [0, 1, 2]
    third.close()


def test_two_processes_logging_at_once_never_repeat_an_id(tmp_path):
    from hfa_marl import TrainingSession

    counts: Counter = Counter()
    for i in range(10):
        log = tmp_path / f"l{i}.jsonl"
        log_session(log).close()

        def write(log: Path = log) -> None:
            from hfa_marl.errors import ValidationError

            try:
                s = TrainingSession.resume(log)
                for _ in range(30):
                    s.record("forward", [0.5], "rotate-left")
                s.close()
            except ValidationError as err:
                assert str(log) in str(err)
                raise SystemExit(3) from None

        pids = [fork(write) for _ in range(2)]
        codes = sorted(os.WEXITSTATUS(wait(p)) for p in pids)
        counts[f"exit codes {codes}"] += 1
        ids = [e.id for e in TrainingSession.resume(log).examples]
        assert len(set(ids)) == len(ids) and len(ids) in (30, 60)
    report("two sessions on one log", counts)


def test_resume_of_a_bad_log_names_the_file(tmp_path):
    from hfa_marl import TrainingSession
    from hfa_marl.errors import ValidationError

    log = tmp_path / "h.jsonl"
    log.write_text('{"type": "session", "version": 1, "states": []}\n')
    with pytest.raises(ValidationError, match=r"h\.jsonl: line 1: not a session "
                       "header"):
        TrainingSession.resume(log)
    log.write_bytes(b"\x89PNG\r\n\x1a\n\xff\xfe\n")
    with pytest.raises(ValidationError, match=r"h\.jsonl: line 1: not text"):
        TrainingSession.resume(log)
    log.unlink()
    os.mkfifo(log)
    with pytest.raises(ValidationError, match=r"h\.jsonl: not a regular file"):
        TrainingSession.resume(log)


# ------------------------------------------------------------- hostile files


@pytest.fixture
def lib_dir(tmp_path) -> Path:
    version(1).save(tmp_path / "lib")
    (tmp_path / "lib" / MANIFEST).unlink()  # so a hand-made file is read as is
    return tmp_path / "lib"


@pytest.fixture
def alarm():
    """Fail instead of hanging."""
    def hang(*_):
        raise TimeoutError("hung")

    old = signal.signal(signal.SIGALRM, hang)
    signal.alarm(20)
    yield
    signal.alarm(0)
    signal.signal(signal.SIGALRM, old)


def deep(n: int) -> str:
    return '{"schema": 1, "name": "x", "description": ' + "[" * n + "]" * n + "}"


HOSTILE = {
    "a FIFO": (lambda p: os.mkfifo(p), r"not a regular file \(a FIFO\)"),
    "linked to /dev/zero": (lambda p: os.symlink("/dev/zero", p),
                            r"not a regular file \(a device\)"),
    "a folder": (lambda p: p.mkdir(), r"not a regular file \(a folder\)"),
    "over the size limit": (lambda p: p.write_text(" " * 5000 + "{}"),
                            "over the limit of 4096 bytes"),
    "nested 3,000 deep": (lambda p: p.write_text(deep(3000)),
                          "line 1 column .*: JSON nested more than 32 levels"),
    "nested 40 deep": (lambda p: p.write_text(deep(40)),
                       r"description\[0\]\[0\].*: JSON nested more than 32"),
    "a 5,000-digit integer": (
        lambda p: p.write_text('{"schema": 1, "name": "x", "states": [{"n": '
                               + "9" * 5000 + "}]}"),
        r"states\[0\]\.n: an integer of 5000 digits \(at most 100\)"),
}


@pytest.mark.parametrize("kind", list(HOSTILE))
def test_hostile_library_files_are_one_library_error(lib_dir, kind, monkeypatch,
                                                     alarm, capsys):
    from hfa_marl.cli import main

    if kind == "over the size limit":
        monkeypatch.setenv("HFA_MARL_MAX_FILE_BYTES", "4096")
    make, message = HOSTILE[kind]
    make(lib_dir / "x.json")
    with pytest.raises(LibraryError, match=message) as err:
        load_library(lib_dir)
    assert "x.json" in str(err.value)
    assert main(["library", "list", str(lib_dir)]) == 2
    line = capsys.readouterr().err
    assert line.count("\n") == 1 and "x.json" in line


def chain_tree(depth: int) -> dict:
    """A valid decision tree that is a chain ``depth`` tests long."""
    nodes, leaves = [], []
    for i in range(depth):
        nodes.append({"feature": 0, "lo": 0.0, "hi": float(i + 1),
                      "inside": len(nodes) + 1, "outside": len(nodes) + 2})
        nodes.append({"leaf": len(leaves)})
        leaves.append([1.0, 0.0])
    nodes.append({"leaf": len(leaves)})
    leaves.append([0.0, 1.0])
    return {"format": "hfa-marl/decision-tree", "version": 1,
            "classes": ["fwd", "left"], "kinds": ["continuous", "categorical"],
            "nodes": nodes,
            "leaves": leaves}


def test_a_chain_tree_too_deep_to_show_is_a_library_error(lib_dir, capsys):
    from hfa_marl.cli import main

    p = lib_dir / "go-to.json"
    data = json.loads(p.read_text())
    data["transitions"][1] = {"kind": "tree", "tree": chain_tree(1000)}
    p.write_text(json.dumps(data))
    with pytest.raises(LibraryError, match=r"go-to\.json: transitions\[1\]\.tree"
                       r"\.nodes: the tree is 1001 levels deep \(at most 200\)"):
        load_library(lib_dir)
    assert main(["show", "go-to", "--library", str(lib_dir)]) == 2
    assert "1001 levels deep" in capsys.readouterr().err
    data["transitions"][1] = {"kind": "tree", "tree": chain_tree(150)}
    p.write_text(json.dumps(data))
    assert main(["show", "go-to", "--library", str(lib_dir)]) == 0  # deep but fine


@pytest.mark.parametrize("suffix,content,message", [
    (".json", "[" * 3000 + "]" * 3000, "JSON nested more than 32"),
    (".json", '[{"yield": ' + "1" * 5000 + "}]", r"\[0\]\.yield: an integer of 5000"),
    (".csv", "behavior,yield\nf," + "1" * 5000 + "\n",
     "line 2: yield: a number of 5000"),
    (".json", None, r"not a regular file \(a FIFO\)"),
])
def test_hostile_records_files_are_one_records_error(tmp_path, suffix, content,
                                                     message, alarm, capsys):
    from hfa_marl.analysis.records import RecordsError, load_records
    from hfa_marl.cli import main

    p = tmp_path / f"r{suffix}"
    if content is None:
        os.mkfifo(p)
    else:
        p.write_text(content)
    with pytest.raises(RecordsError, match=message):
        load_records(p)
    assert main(["plot", str(p), "--out", str(tmp_path / "y.png")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and p.name in err


# ---------------------------------------------------------------- bad values


def one_line(capsys, code: int, *needles: str) -> str:
    out = capsys.readouterr()
    assert code == 2, out
    assert out.err.count("\n") == 1 and out.err.startswith("hfa-marl: error: ")
    for n in needles:
        assert n in out.err, out.err
    return out.err


@pytest.mark.parametrize("argv,needles", [
    (["library", "list", "--out", "x"], ["library list does not use --out"]),
    (["library", "validate", "--seed", "3"], ["does not use --seed"]),
    (["plot", "r.json", "--out", "noext"], ["--out noext", ".png"]),
    (["plot", "r.json", "--out", "afile/x.png"], ["afile is a file, not a folder"]),
    (["eval", "random", "--out", "afile/x.csv"], ["afile is a file, not a folder"]),
    (["train", "nosuch", "--out", "lib"], ["'nosuch'", "trainable"]),
    (["train", "go-to", "--out", "afile"], ["--out afile: is a file"]),
    (["library", "build", "--out", "afile"], ["--out afile: is a file"]),
    (["demo", "--out", "afile/d"], ["afile is a file, not a folder"]),
    (["show", "forage", "--png", "afile/f.png"], ["afile is a file, not a folder"]),
    (["show", "forage", "--no-children"], ["does not use --no-children"]),
    (["run", "forage", "--gif", "afile/r.gif"], ["afile is a file, not a folder"]),
    (["run", "forage", "--frame-every", "3"], ["does not use --frame-every"]),
])
def test_bad_values_fail_at_once_with_one_line(tmp_path, monkeypatch, capsys,
                                               argv, needles):
    from hfa_marl.cli import main

    monkeypatch.chdir(tmp_path)
    (tmp_path / "afile").write_text("")
    (tmp_path / "r.json").write_text('[{"behavior": "f", "n_agents": 1, '
                                     '"yield": 1}]')
    t = time.perf_counter()
    one_line(capsys, main(argv), *needles)
    assert time.perf_counter() - t < 5  # checked before any work
    assert not (tmp_path / "noext").exists() and not (tmp_path / "noext.png").exists()


def test_a_closed_pipe_is_not_an_error(tmp_path):
    import subprocess
    import sys

    folder = tmp_path / "lib"
    version(1, n_extra=200).save(folder)
    proc = subprocess.run(
        f"{sys.executable} -m hfa_marl.cli library list {folder} | head -1",
        shell=True, capture_output=True, text=True, timeout=60)
    assert proc.stdout.count("\n") == 1 and proc.stderr == ""


# ----------------------------------------------------------- dying workers


class KilledWorker(Exception):
    """Stands in for distributed.KilledWorker (matched by name, as Dask's is)."""


class FlakyDask:
    """An executor whose workers keep dying on the episode of seed 3."""

    def submit(self, fn, *args, **kwargs):
        from concurrent.futures import Future

        fut: Future = Future()
        if args[0].seed == 3:
            fut.set_exception(KilledWorker(
                "Attempted to run task run_episode-1f2e on 3 different workers, "
                "but all those workers died while running it"))
        else:
            fut.set_result(fn(*args, **kwargs))
        return fut

    def shutdown(self, *a, **k):
        pass


class BrokenPool:
    """A process pool whose worker dies running the episode of seed 3: that
    future and every later one fail with BrokenProcessPool, as a real pool's do
    (a real pool killed from outside can hang its own shutdown, so it is not used
    in a test)."""

    def __init__(self):
        self.broken = False

    def submit(self, fn, *args, **kwargs):
        from concurrent.futures import Future
        from concurrent.futures.process import BrokenProcessPool

        fut: Future = Future()
        self.broken = self.broken or args[0].seed == 3
        if self.broken:
            fut.set_exception(BrokenProcessPool(
                "A process in the process pool was terminated abruptly while the "
                "future was running or pending."))
        else:
            fut.set_result(fn(*args, **kwargs))
        return fut


EVAL = {"n_agents": 2, "seeds": range(5), "ticks": 5, "progress": False}


def test_dask_workers_that_keep_dying_keep_the_finished_records():
    from hfa_marl.analysis.evaluate import EvaluationError, evaluate

    with pytest.raises(EvaluationError) as err:
        evaluate("random", executor=FlakyDask(), **EVAL)
    assert [r["seed"] for r in err.value.records] == [0, 1, 2, 4]
    assert [e.seed for e in err.value.failed] == [3]
    msg = str(err.value)
    assert "random on 2 agents, seed 3" in msg and "kept dying (KilledWorker" in msg
    assert "4 of 5 episodes finished" in msg and "\n" not in msg


def test_a_dead_pool_worker_is_not_called_a_missing_main_guard():
    from hfa_marl.analysis.evaluate import EvaluationError, evaluate

    with pytest.raises(EvaluationError) as err:
        evaluate("random", executor=BrokenPool(), **EVAL)
    msg = str(err.value)
    assert "a process-pool worker died running random on 2 agents, seed 3" in msg
    assert "__main__" not in msg  # pytest's __main__ has its guard
    assert "2 episodes lost, 3 of 5 episodes finished" in msg
    assert [r["seed"] for r in err.value.records] == [0, 1, 2]


@pytest.mark.parametrize("suffix", [".csv", ".json"])
def test_eval_writes_the_finished_records_marked_incomplete(tmp_path, monkeypatch,
                                                            capsys, suffix):
    import hfa_marl.cli
    from hfa_marl.analysis.records import incomplete_reason, load_records

    monkeypatch.setattr(hfa_marl.cli, "_dask_executor",
                        lambda address, workers: (FlakyDask(), lambda: None))
    out = tmp_path / f"r{suffix}"
    code = hfa_marl.cli.main(["eval", "random", "--agents", "2", "--seeds", "5",
                              "--ticks", "5", "--dask", "local", "-q",
                              "--out", str(out)])
    line = one_line(capsys, code, "KilledWorker", "wrote the 4 finished records",
                    "marked incomplete")
    assert "seed 3" in line
    assert [r["seed"] for r in load_records(out)] == [0, 1, 2, 4]
    assert "KilledWorker" in incomplete_reason(out)
