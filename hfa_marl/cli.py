"""The ``hfa-marl`` command: train, run, evaluate, plot and inspect behaviors.

``main(argv) -> int`` is the entry point (``[project.scripts]``); every subcommand's
``--help`` has usage examples. Errors the user can fix (bad arguments, missing
files, bad libraries, unknown behaviors) print one line, ``hfa-marl: error: ...``,
on stderr and exit with status 2; no traceback. Long work shows a tqdm progress bar
on stderr (``--quiet`` turns bars off).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from hfa_marl.errors import HFAError

PROG = "hfa-marl"


_EXAMPLES = {
    "demo": """\
examples:
  hfa-marl demo --out demo-out              # the whole story in under two minutes
  hfa-marl demo --out demo-out --quick      # a smaller, faster run
  hfa-marl demo --out d --agents 1000 --seeds 5 --ticks 2000
  hfa-marl demo --out d --team-size 10        # a team controller beside them""",
    "train": """\
examples:
  hfa-marl train forage --out mylib          # go-to, harvest, deposit, forage
  hfa-marl train go-to --out mylib --seed 3
  hfa-marl train harvest --out mylib --interactive""",
    "run": """\
examples:
  hfa-marl run forage --agents 100 --ticks 1000 --library mylib
  hfa-marl run forage --agents 50 --ticks 400 --gif run.gif
  hfa-marl run go-to --bind A=station --agents 10 --ticks 200
  hfa-marl run forage-team --agents 50 --team-size 10   # a controller per team
  hfa-marl run hand-coded --agents 100 --env arena_size=200 --env n_food_patches=12""",
    "eval": """\
examples:
  hfa-marl eval forage hand-coded random --agents 10 100 --seeds 5 --out records.csv
  hfa-marl eval forage-team forage --agents 50 --team-size 10 --out teams.csv
  hfa-marl eval forage --library mylib --ticks 2000 --out records.json
  hfa-marl eval forage --dask local --out records.csv
  hfa-marl eval forage --dask tcp://scheduler:8786 --agents 1000 --out big.csv""",
    "plot": """\
examples:
  hfa-marl plot records.csv --out yield.png
  hfa-marl plot records.json --value yield_per_agent --out per-agent.png
  hfa-marl plot study.csv --kind sample-efficiency --out efficiency.png""",
    "show": """\
examples:
  hfa-marl show forage                       # the hierarchy as text
  hfa-marl show go-to --library mylib --dot > go-to.dot && dot -Tsvg go-to.dot
  hfa-marl show forage --png forage.png""",
    "library": """\
examples:
  hfa-marl library list
  hfa-marl library validate mylib
  hfa-marl library build --out mylib --seed 1   # train every shipped behavior
  hfa-marl library build --shipped              # regenerate the shipped library""",
}

_DESCRIPTION = """\
Train hierarchical finite-state automata (HFAs) from demonstration and run them on
many agents in the foraging world.

examples:
  hfa-marl demo --out demo-out
  hfa-marl library list
  hfa-marl show forage
  hfa-marl run forage --agents 100 --ticks 1000
  hfa-marl eval forage hand-coded random --agents 10 100 --out records.csv
  hfa-marl plot records.csv --out yield.png"""


# ------------------------------------------------------------------- helpers


class _Progress:
    """A tqdm bar fed by ``progress(message)`` callbacks: one step a message."""

    def __init__(self, desc: str, total: int | None, enabled: bool):
        from tqdm.auto import tqdm

        self.bar = tqdm(desc=desc, total=total, file=sys.stderr, disable=not enabled,
                        unit="step", leave=False)
        self._started = False

    def __call__(self, message: str) -> None:
        if self._started:
            self.bar.update(1)
        self._started = True
        self.bar.set_postfix_str(str(message))

    def close(self) -> None:
        if self._started:
            self.bar.update(1)
        self.bar.close()


def _library(path: str | None) -> Any:
    from hfa_marl.library import load_library

    return load_library(path)


def _hfa(name: str, library: str | None, lib: Any = None) -> Any:
    lib = _library(library) if lib is None else lib
    if name not in lib:
        where = library or "the shipped library"
        raise HFAError(
            f"behavior {name!r} is not in {where}; known: {sorted(lib)}"
        )
    return lib[name]


def _key_values(items: Sequence[str] | None, what: str) -> dict[str, Any]:
    """``key=value`` pairs; values parsed as JSON when they are JSON (50, true)."""
    out: dict[str, Any] = {}
    for item in items or ():
        key, sep, raw = item.partition("=")
        if not sep or not key:
            raise ValueError(f"{what} {item!r}: expected KEY=VALUE")
        try:
            out[key] = json.loads(raw)
        except json.JSONDecodeError:
            out[key] = raw
    return out


def _env_kwargs(items: Sequence[str] | None,
                n_agents: int | Sequence[int] = ()) -> dict[str, Any]:
    from hfa_marl.envs.config import ForagingConfig

    kw = _key_values(items, "--env")
    for bad in ("n_agents", "max_cycles"):
        if bad in kw:
            raise ValueError(
                f"--env {bad}=...: use --agents / --ticks instead"
            )
    counts = [n_agents] if isinstance(n_agents, int) else list(n_agents) or [None]
    for n in counts:  # a layout may place agents: check with the counts asked for
        try:
            ForagingConfig.from_kwargs(**kw, **({} if n is None else {"n_agents": n}))
        except TypeError as err:
            raise ValueError(str(err)) from None
    return kw


def _bindings(items: Sequence[str] | None) -> dict[str, str]:
    return {k: str(v) for k, v in _key_values(items, "--bind").items()}


def _positive(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {v}")
    return v


def _nonneg(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {v}")
    return v


def _say(text: str) -> None:
    print(text, flush=True)


def _check_out(path: str | Path, flag: str, *, folder: bool) -> Path:
    """Fail before any work if ``path`` cannot be written: a folder (``folder``)
    or a file whose every existing ancestor must be a folder."""
    out = Path(path)
    if out.exists() and out.is_dir() != folder:
        raise HFAError(f"{flag} {out}: "
                       + ("is a file, not a folder" if folder else "is a folder"))
    for parent in out.parents:
        if parent.exists():
            if not parent.is_dir():
                raise HFAError(f"{flag} {out}: {parent} is a file, not a folder")
            if not os.access(parent, os.W_OK | os.X_OK):
                raise HFAError(f"{flag} {out}: {parent} is not writable")
            break
    return out


def _unused(command: str, options: dict[str, bool]) -> None:
    """Refuse options the command does not use instead of ignoring them."""
    given = [opt for opt, on in options.items() if on]
    if given:
        raise HFAError(f"{command} does not use {', '.join(given)}")


# ------------------------------------------------------------------- commands


def cmd_library(args: argparse.Namespace) -> int:
    if args.action == "build":
        from hfa_marl.envs.build import build_library
        from hfa_marl.library import default_library_path

        if not args.out and not args.shipped:
            raise HFAError(
                "library build: say where to write: --out DIR (a folder of your "
                "own) or --shipped (regenerate the shipped library in place)"
            )
        out = default_library_path() if args.shipped else Path(args.out)
        _check_out(out, "--out", folder=True)  # before the build, not after
        progress = _Progress("build library", None, not args.quiet)
        try:
            lib = build_library(args.seed, out, progress=progress)
        finally:
            progress.close()
        _say(f"built {len(lib)} behaviors into {out}: {', '.join(sorted(lib))}")
        return 0
    _unused(f"library {args.action}", {
        "--out": args.out is not None, "--shipped": bool(getattr(args, "shipped", 0)),
        "--seed": args.seed != 0})
    lib = _library(args.dir)
    if args.action == "list":
        _say(f"{len(lib)} behaviors in {lib.path}")
        for name in lib.order():
            h = lib[name]
            params = f"({', '.join(h.parameters)})" if h.parameters else ""
            desc = f"  {h.description}" if h.description else ""
            _say(f"  {name + params:<20} {len(h.states):>2} states, depth {h.depth()}"
                 f"{desc}")
        return 0
    return _validate(lib)


def _validate(lib: Any) -> int:
    """Load (already done) and ground every behavior against a default foraging
    world, parameters bound to ``station``; then run it a few ticks."""
    import numpy as np

    from hfa_marl.controllers import TeamRunner
    from hfa_marl.envs.world import ForagingWorld
    from hfa_marl.runners import runner_for

    problems = 0
    for name in lib.order():
        h = lib[name]
        bind = dict.fromkeys(h.parameters, "station")
        pairs = ", ".join(f"{k}={v}" for k, v in bind.items())
        how = f" (with {pairs})" if bind else ""
        try:
            world = ForagingWorld(n_agents=4, max_cycles=20)
            group = runner_for(h, world, bind=bind, library=lib)
            if isinstance(group, TeamRunner):
                how = " (as a team controller)"
            obs = world.reset(0)
            group.reset(0)
            for _ in range(20):
                obs, *_ = world.step(np.asarray(group.act_array(obs)))
        except (HFAError, ValueError) as err:
            problems += 1
            _say(f"  problem  {name}: {_one_line(err)}")
            continue
        _say(f"  ok       {name}: grounds and runs on foraging_v0{how}")
    _say(f"{len(lib)} behaviors in {lib.path}: "
         + ("all valid" if not problems else f"{problems} with problems"))
    return 1 if problems else 0


def cmd_show(args: argparse.Namespace) -> int:
    from hfa_marl.display import to_dot, to_text

    if args.png:
        _check_out(args.png, "--png", folder=False)
    _unused("show without --png", {"--no-children": args.no_children and not args.png})
    hfa = _hfa(args.behavior, args.library)
    if args.dot:
        sys.stdout.write(to_dot(hfa))
    elif not args.png:
        sys.stdout.write(to_text(hfa))
    if args.png:
        from hfa_marl.analysis.plots import plot_hfa

        out = Path(args.png)
        out.parent.mkdir(parents=True, exist_ok=True)
        plot_hfa(hfa, children=not args.no_children).savefig(out)
        print(f"wrote {out}", file=sys.stderr)
    return 0


def cmd_plot(args: argparse.Namespace) -> int:
    from hfa_marl.analysis.plots import plot_sample_efficiency, plot_yield
    from hfa_marl.analysis.records import load_records

    out = _check_out(args.out, "--out", folder=False)  # before reading or drawing
    formats = _image_formats()
    if out.suffix.lower().lstrip(".") not in formats:
        raise HFAError(
            f"--out {out}: say the image format by the file's extension: one of "
            f"{', '.join('.' + f for f in sorted(formats))}"
        )
    records = load_records(args.records)
    if not records:
        raise ValueError(f"{args.records}: holds no records")
    kind = args.kind
    if kind == "auto":
        kind = "sample-efficiency" if "relative_yield" in records[0] else "yield"
    if kind == "yield":
        fig = plot_yield(records, value=args.value or "yield")
    else:
        fig = plot_sample_efficiency(records, y=args.value or "relative_yield")
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    _say(f"wrote {out} ({kind}, {len(records)} records)")
    return 0


def _image_formats() -> set[str]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    return set(FigureCanvasAgg(Figure()).get_supported_filetypes())


def _make_actor(behavior: str, world: Any, args: argparse.Namespace) -> Any:
    """A Group (or a team, for a controller) for a library behavior, or a scripted
    baseline."""
    from hfa_marl.analysis.evaluate import BASELINES, baseline_policy
    from hfa_marl.runners import runner_for

    if behavior in BASELINES:
        return baseline_policy(behavior, world, seed=args.seed)
    lib = _library(args.library)
    return runner_for(_hfa(behavior, args.library, lib), world,
                      bind=_bindings(args.bind), library=lib,
                      team_size=args.team_size)


def cmd_run(args: argparse.Namespace) -> int:
    from hfa_marl.analysis.plots import animate_run, record_run
    from hfa_marl.envs.world import ForagingWorld

    if args.gif:
        _check_out(args.gif, "--gif", folder=False)
    if args.frames:
        _check_out(args.frames, "--frames", folder=True)
    _unused("run without --gif or --frames", {
        "--frame-every": args.frame_every is not None and not (args.gif or args.frames),
    })
    env = _env_kwargs(args.env, args.agents)
    world = ForagingWorld(**env, n_agents=args.agents, max_cycles=args.ticks)
    actor = _make_actor(args.behavior, world, args)
    want_frames = bool(args.gif or args.frames)
    every = args.frame_every or max(1, args.ticks // 60)
    t0 = time.perf_counter()
    rec = record_run(world, actor, args.ticks, seed=args.seed,
                     frame_every=every if want_frames else 0, progress=not args.quiet,
                     track=False)
    wall = time.perf_counter() - t0
    total = world.food_ledger()["deposited"]
    _say(f"{args.behavior} on {args.agents} agents, {args.ticks} ticks, "
         f"seed {args.seed}: yield {total} ({total / args.agents:.2f} per agent) "
         f"in {wall:.1f} s")
    if args.frames:
        from PIL import Image

        folder = Path(args.frames)
        folder.mkdir(parents=True, exist_ok=True)
        for k, frame in enumerate(rec.frames):
            Image.fromarray(frame).save(folder / f"frame-{k:04d}.png")
        _say(f"wrote {len(rec.frames)} frames to {folder}")
    if args.gif:
        animate_run(rec, args.gif, fps=args.fps)
        _say(f"wrote {args.gif}")
    return 0


def _dask_executor(address: str, workers: int | None) -> tuple[Any, Callable[[], None]]:
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        raise HFAError(
            "--dask needs Dask: pip install 'hfa-marl[distributed]'"
        ) from None
    if address == "local":
        cluster = LocalCluster(n_workers=workers or min(2, os.cpu_count() or 1),
                               threads_per_worker=1, dashboard_address="127.0.0.1:0")
        client = Client(cluster)

        def close() -> None:
            client.close()
            cluster.close()
    else:
        try:
            client = Client(address, timeout=10)
        except (OSError, TimeoutError) as err:
            raise HFAError(f"cannot reach the Dask scheduler at {address}: {err}") \
                from None

        def close() -> None:
            client.close()

    return client.get_executor(pure=False), close


def cmd_eval(args: argparse.Namespace) -> int:
    from hfa_marl.analysis.evaluate import BASELINES, EvaluationError, evaluate
    from hfa_marl.analysis.records import format_table, save_records, summarize

    out = Path(args.out)
    if out.suffix.lower() not in (".csv", ".json"):
        raise ValueError(f"--out {out}: records are written as .csv or .json")
    _check_out(out, "--out", folder=False)  # before the episodes, not after
    library = None
    if any(b not in BASELINES for b in args.behaviors):
        library = _library(args.library)
    env = _env_kwargs(args.env, args.agents)
    executor, close = (None, lambda: None)
    if args.dask:
        executor, close = _dask_executor(args.dask, args.workers)
    try:
        records = evaluate(args.behaviors, n_agents=args.agents,
                           seeds=range(args.seeds), ticks=args.ticks,
                           env_kwargs=env or None,
                           bind=_bindings(args.bind), executor=executor,
                           team_size=args.team_size,
                           progress=not args.quiet, library=library,
                           max_workers=args.workers)
    except EvaluationError as err:  # keep what finished, marked as incomplete
        save_records(err.records, out, incomplete=str(err))
        raise HFAError(
            f"{err}; wrote the {len(err.records)} finished records to {out}, "
            "marked incomplete"
        ) from None
    finally:
        close()
    save_records(records, out)
    sys.stdout.write(format_table(summarize(records)))
    _say(f"wrote {len(records)} records to {out}")
    return 0


def cmd_train(args: argparse.Namespace) -> int:
    out = Path(args.out)
    if args.interactive:
        from hfa_marl.envs import trainer

        return int(trainer.main(args.behavior, out=out, seed=args.seed,
                                library=args.library) or 0)
    from hfa_marl.envs.lessons import FORAGE, train_forage_hierarchy
    from hfa_marl.library import Library

    _check_out(out, "--out", folder=True)  # before the training, not after
    trainable = _trainable()
    if trainable is not None and args.behavior not in trainable:
        raise HFAError(
            f"no scripted demonstrator trains {args.behavior!r}; trainable: "
            f"{sorted(trainable)}"
        )
    progress = _Progress(f"train {args.behavior}", len(FORAGE)
                         if args.behavior in FORAGE else None, not args.quiet)
    try:
        if args.behavior in FORAGE:
            from hfa_marl.analysis.demo import clear_logs

            clear_logs(out / "logs")  # a session would resume from an old log
            lib = train_forage_hierarchy(args.seed, progress=progress,
                                         log_dir=out / "logs")
        else:
            from hfa_marl.envs.build import train_library

            lib = train_library(args.seed, progress=progress)
    finally:
        progress.close()
    if args.behavior not in lib:
        raise HFAError(
            f"no scripted demonstrator trains {args.behavior!r}; trainable: "
            f"{sorted(lib)}"
        )
    chosen = Library([lib[args.behavior]])
    stale = chosen.stale_dependents(out)
    if stale and args.with_dependents:
        missing = [d for d in stale if d not in lib]
        if missing:
            raise HFAError(
                f"{out}: {', '.join(missing)} {'is' if len(missing) == 1 else 'are'} "
                f"built on {args.behavior!r} but no scripted demonstrator trains "
                "them; save to another folder"
            )
        for d in stale:  # retrained by this run on the new behavior
            chosen.add(lib[d])
    elif stale:
        deps = ", ".join(stale)
        raise HFAError(
            f"{out}: {deps} in that folder {'is' if len(stale) == 1 else 'are'} "
            f"built on the {args.behavior!r} it holds; saving a new "
            f"{args.behavior!r} alone would leave them running a child they were "
            "never trained on. Pass --with-dependents to save them retrained by "
            "this run too, or --out another folder"
        )
    chosen.save(out)
    _say(f"trained {args.behavior}; saved {', '.join(chosen.order())} to {out}")
    return 0


def _trainable() -> set[str] | None:
    """The behaviors the scripted demonstrators train (None: unknown)."""
    try:
        from hfa_marl.envs.coach import NAME as TEAM
        from hfa_marl.envs.lessons import FORAGE, NAVIGATION
    except ImportError:
        return None
    return {*FORAGE, TEAM, *NAVIGATION}


def cmd_demo(args: argparse.Namespace) -> int:
    from hfa_marl.analysis.demo import run_demo
    from hfa_marl.envs.lessons import train_forage_hierarchy

    _check_out(args.out, "--out", folder=True)  # before the training, not after
    run_demo(Path(args.out), agents=args.agents, seeds=args.seeds, ticks=args.ticks,
             quick=args.quick, seed=args.seed, gif=not args.no_gif,
             workers=args.workers, progress=not args.quiet, say=_say,
             trainer=train_forage_hierarchy, team_size=args.team_size)
    return 0


# -------------------------------------------------------------------- parser


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (exposed for docs and tests)."""
    from hfa_marl import __version__

    fmt = argparse.RawDescriptionHelpFormatter
    p = argparse.ArgumentParser(prog=PROG, description=_DESCRIPTION,
                                formatter_class=fmt)
    p.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("-q", "--quiet", action="store_true",
                        help="no progress bars")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    def command(name: str, help: str) -> argparse.ArgumentParser:
        return sub.add_parser(name, help=help, description=help, epilog=_EXAMPLES[name],
                              formatter_class=fmt, parents=[common])

    d = command("demo", "the main job: train the forage hierarchy from the scripted "
                "demonstrators, broadcast it to a group, evaluate it beside the "
                "baselines, and write a table, plots and a GIF")
    d.add_argument("--out", required=True, metavar="DIR", help="output folder")
    d.add_argument("--agents", type=_positive, default=None,
                   help="agents in the group (default 100; 20 with --quick)")
    d.add_argument("--seeds", type=_positive, default=None,
                   help="evaluation seeds (default 3; 2 with --quick)")
    d.add_argument("--ticks", type=_positive, default=None,
                   help="ticks per episode (default 1000; 300 with --quick)")
    d.add_argument("--seed", type=_nonneg, default=0, help="training seed (default 0)")
    d.add_argument("--quick", action="store_true", help="smaller defaults, faster")
    d.add_argument("--no-gif", action="store_true", help="skip the animated GIF")
    d.add_argument("--workers", type=_nonneg, default=None,
                   help="evaluation processes (default min(2, cores); 0: this process)")
    d.add_argument("--team-size", type=_positive, default=None, metavar="K",
                   help="also train the forage-team controller and evaluate it with "
                        "its agents in teams of K")
    d.set_defaults(func=cmd_demo)

    t = command("train", "train a behavior with the scripted demonstrators (or "
                "interactively) and save it, with its children, into a library folder; "
                "the demonstration logs go to DIR/logs (replaced on each run)")
    t.add_argument("behavior", help="go-to, harvest, deposit, forage, ...")
    t.add_argument("--out", required=True, metavar="DIR",
                   help="library folder to write")
    t.add_argument("--seed", type=_nonneg, default=0)
    t.add_argument("--interactive", action="store_true",
                   help="demonstrate at the keyboard instead of by script")
    t.add_argument("--library", metavar="DIR",
                   help="library of existing behaviors (interactive training)")
    t.add_argument("--with-dependents", action="store_true",
                   help="if DIR holds behaviors built on this one (forage on go-to), "
                   "save them too, retrained by this run on the new version "
                   "(without it such a save is refused)")
    t.set_defaults(func=cmd_train)

    r = command("run", "run a behavior (a library HFA, hand-coded or random) on N "
                "agents and print the yield; optionally write frames or a GIF")
    r.add_argument("behavior")
    r.add_argument("--agents", type=_positive, default=100)
    r.add_argument("--ticks", type=_positive, default=1000)
    r.add_argument("--seed", type=_nonneg, default=0)
    r.add_argument("--library", metavar="DIR", help="default: the shipped library")
    r.add_argument("--bind", action="append", metavar="PARAM=TARGET",
                   help="ground a parameter, e.g. A=station (repeatable)")
    r.add_argument("--env", action="append", metavar="KEY=VALUE",
                   help="a foraging_v0 parameter, e.g. arena_size=200 (repeatable)")
    r.add_argument("--gif", metavar="PATH", help="write an animated GIF of the run")
    r.add_argument("--frames", metavar="DIR", help="write PNG frames into DIR")
    r.add_argument("--frame-every", type=_positive, default=None, metavar="K",
                   help="a frame every K ticks (default: about 60 frames)")
    r.add_argument("--fps", type=_positive, default=12)
    r.add_argument("--team-size", type=_positive, default=None, metavar="K",
                   help="a team controller: consecutive teams of K agents (default: "
                        "one team of all); an ordinary behavior ignores it")
    r.set_defaults(func=cmd_run)

    e = command("eval", "batch evaluation: one episode per (behavior, agent count, "
                "seed) on a process pool or Dask; records to CSV or JSON")
    e.add_argument("behaviors", nargs="+", metavar="BEHAVIOR",
                   help="library names, hand-coded, random")
    e.add_argument("--agents", type=_positive, nargs="+", default=[10])
    e.add_argument("--seeds", type=_positive, default=5, help="seeds 0..N-1")
    e.add_argument("--ticks", type=_positive, default=1000)
    e.add_argument("--out", required=True, metavar="PATH", help="records.csv or .json")
    e.add_argument("--library", metavar="DIR", help="default: the shipped library")
    e.add_argument("--bind", action="append", metavar="PARAM=TARGET")
    e.add_argument("--env", action="append", metavar="KEY=VALUE")
    e.add_argument("--team-size", type=_positive, default=None, metavar="K",
                   help="team controllers: consecutive teams of K agents (default: "
                        "one team of all); ordinary behaviors ignore it")
    e.add_argument("--workers", type=_nonneg, default=None,
                   help="processes (default min(2, cores); 0: this process)")
    e.add_argument("--dask", metavar="ADDRESS",
                   help="run on a Dask cluster (tcp://host:8786) or 'local'")
    e.set_defaults(func=cmd_eval)

    pl = command("plot", "plot saved records (yield against agent count, or "
                 "sample-efficiency curves) to an image")
    pl.add_argument("records", help="records.csv or .json")
    pl.add_argument("--out", required=True, metavar="PATH",
                    help="image (png, svg, pdf)")
    pl.add_argument("--kind", choices=("auto", "yield", "sample-efficiency"),
                    default="auto")
    pl.add_argument("--value", help="the field to plot (yield, yield_per_agent, ...)")
    pl.set_defaults(func=cmd_plot)

    s = command("show", "print an HFA as text, Graphviz DOT (--dot), or draw its state "
                "diagram (--png)")
    s.add_argument("behavior")
    s.add_argument("--library", metavar="DIR", help="default: the shipped library")
    s.add_argument("--dot", action="store_true", help="Graphviz DOT on stdout")
    s.add_argument("--png", metavar="PATH", help="draw the state diagram")
    s.add_argument("--no-children", action="store_true",
                   help="with --png: the behavior alone, not its children")
    s.set_defaults(func=cmd_show)

    lb = command("library", "list, validate or (re)build a behavior library")
    lb.add_argument("action", choices=("list", "validate", "build"))
    lb.add_argument("dir", nargs="?", metavar="DIR",
                    help="library folder (list, validate; default: the shipped one)")
    where = lb.add_mutually_exclusive_group()
    where.add_argument("--out", metavar="DIR", help="build: the folder to write")
    where.add_argument("--shipped", action="store_true",
                       help="build: regenerate the shipped library in place "
                       "(build needs --out or --shipped)")
    lb.add_argument("--seed", type=_nonneg, default=0, help="build: training seed")
    lb.set_defaults(func=cmd_library)
    return p


def _quiet_stdout() -> None:
    """Point stdout at /dev/null, so the interpreter's final flush into a closed
    pipe is silent too."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError, AttributeError):
        pass


def _one_line(err: BaseException) -> str:
    text = str(err) if str(err) else type(err).__name__
    if isinstance(err, KeyError) and err.args:
        text = str(err.args[0])
    return " ".join(text.split())


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit status (2 for errors)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exit_:  # --help, --version and usage errors
        return int(exit_.code or 0) if not isinstance(exit_.code, str) else 2
    try:
        return int(args.func(args))
    except BrokenPipeError:  # `hfa-marl ... | head`: the reader left; say nothing
        _quiet_stdout()
        return 141  # 128 + SIGPIPE, what a shell reports for a killed writer
    except (HFAError, ValueError, OSError) as err:
        print(f"{PROG}: error: {_one_line(err)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # python -m hfa_marl.cli
    sys.exit(main())
