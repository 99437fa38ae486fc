"""Packaging: what the wheel ships, the layering of the core and the testbed, and the
names that must not import.

The repository keeps ``hfa_marl/`` (the domain-free core), ``envs/`` and ``analysis/``
(the foraging testbed and batch evaluation) and ``library/`` (the shipped behavior
files) side by side; pyproject.toml maps them to ``hfa_marl``, ``hfa_marl.envs``,
``hfa_marl.analysis`` and the data package ``hfa_marl.shipped``. Nothing else is a
subpackage: ``tests/``, ``benchmarks/`` and the repository root itself are not.
"""

from __future__ import annotations

import ast
import importlib
import importlib.metadata
import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

import hfa_marl
from hfa_marl.library import default_library_path

REPO = Path(__file__).resolve().parent.parent
PACKAGE = Path(hfa_marl.__file__).resolve().parent  # the hfa_marl/ being tested
TESTBED = ("hfa_marl.envs", "hfa_marl.analysis")
#: the one core module that may import the testbed, inside its functions: the
#: command line, which runs the foraging world when a command asks for it
LAZY_TESTBED_IMPORTS = {"cli.py"}
SHIPPED_BEHAVIORS = {"go-to", "harvest", "deposit", "forage"}


def run_python(code: str, *, cwd: Path, env: dict | None = None) -> str:
    proc = subprocess.run(
        [sys.executable, "-c", code],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


# ----------------------------------------------------------------------- the wheel

#: not part of a build: version control, environments, caches and outputs
NOT_SOURCES = shutil.ignore_patterns(
    ".git", ".venv", ".ci-venv", "build", "dist", "*.egg-info", "__pycache__",
    ".hypothesis", ".pytest_cache", ".ruff_cache", "demo-out", "out",
    "dask-scratch-space",
)

IN_THE_BARE_FOLDER = """
import json, sys
import hfa_marl, hfa_marl.envs, hfa_marl.analysis
import hfa_marl.analysis.evaluate, hfa_marl.envs.foraging_v0
from hfa_marl import Group, load_library
from hfa_marl.envs import foraging_v0
from hfa_marl.library import default_library_path

lib = load_library()
env = foraging_v0.parallel_env(n_agents=3, max_cycles=5)
obs, _ = env.reset(seed=0)
group = Group(lib["forage"], env)
group.reset(seed=0)
while env.agents:
    obs, *_ = env.step(group.act(obs))
print(json.dumps({
    "modules": [sys.modules[m].__file__ for m in sys.modules
                if m == "hfa_marl" or m.startswith("hfa_marl.")],
    "library": str(lib.path),
    "default": str(default_library_path()),
    "behaviors": sorted(lib),
    "forage": [s.behavior_name for s in lib["forage"].states],
}))
"""


@pytest.mark.slow
def test_the_wheel_works_from_a_bare_folder_without_the_source(tmp_path):
    """Build the wheel offline (no build isolation: the test extra brings a
    setuptools that builds wheels by itself), install it into a bare folder and use
    it from elsewhere, with nothing but that folder on the path."""
    src = tmp_path / "src"  # a copy: the build never writes into the repository
    shutil.copytree(REPO, src, ignore=NOT_SOURCES)
    dist, bare, elsewhere = tmp_path / "dist", tmp_path / "bare", tmp_path / "work"
    elsewhere.mkdir()
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "-q"]
    subprocess.run(
        [*pip, "wheel", "--no-deps", "--no-build-isolation", "--no-index",
         "-w", str(dist), str(src)],
        check=True, cwd=tmp_path, timeout=600,
    )
    (wheel,) = dist.glob("hfa_marl-*.whl")

    # what it holds: the hfa_marl package only, the behavior files as its data
    names = zipfile.ZipFile(wheel).namelist()
    assert {n.split("/")[0] for n in names} == {
        "hfa_marl", next(n.split("/")[0] for n in names if ".dist-info/" in n)
    }
    shipped = sorted(p.name for p in (REPO / "library").glob("*.json"))
    manifests = [p.name for p in (REPO / "library").glob("*.manifest")]
    assert sorted(
        n.rsplit("/", 1)[1] for n in names if n.startswith("hfa_marl/shipped/")
    ) == sorted([*shipped, *manifests, "__init__.py"])
    assert not [n for n in names if n.startswith("hfa_marl/library/")]
    for sub in ("envs", "analysis"):
        assert f"hfa_marl/{sub}/__init__.py" in names
    assert not [n for n in names if n.startswith(("hfa_marl/tests", "hfa_marl/bench"))]

    subprocess.run(
        [*pip, "install", "--no-deps", "--no-index", "--target", str(bare),
         str(wheel)],
        check=True, cwd=tmp_path, timeout=600,
    )
    env = {**os.environ, "PYTHONPATH": str(bare)}
    got = json.loads(run_python(IN_THE_BARE_FOLDER, cwd=elsewhere, env=env))
    bare = bare.resolve()
    for module in got["modules"]:
        assert Path(module).resolve().is_relative_to(bare), module
    assert Path(got["library"]).resolve() == bare / "hfa_marl" / "shipped"
    assert got["default"] == got["library"]
    assert SHIPPED_BEHAVIORS <= set(got["behaviors"])
    assert set(got["behaviors"]) == {Path(n).stem for n in shipped}
    assert got["forage"] == ["idle", "harvest", "deposit"]

    # the console script runs from the bare folder too
    script = bare / "bin" / "hfa-marl"
    out = subprocess.run(
        [sys.executable, str(script), "library", "list"], cwd=elsewhere, env=env,
        capture_output=True, text=True, timeout=300, check=True,
    ).stdout
    for name in SHIPPED_BEHAVIORS:
        assert name in out


def test_the_shipped_library_is_the_data_package_hfa_marl_shipped():
    import hfa_marl.shipped

    folder = default_library_path()
    assert isinstance(folder, Path) and folder.is_dir()
    assert folder == Path(hfa_marl.shipped.__file__).resolve().parent
    assert SHIPPED_BEHAVIORS <= {p.stem for p in folder.glob("*.json")}
    assert hfa_marl.shipped.__doc__  # it says what it is
    # hfa_marl.library is the module that loads it, not a package of files
    assert not hasattr(importlib.import_module("hfa_marl.library"), "__path__")


# ----------------------------------------------------------------------- layering


def core_modules() -> list[str]:
    """Every module that is a file in the hfa_marl/ folder being tested."""
    return sorted(p.stem for p in PACKAGE.glob("*.py") if p.stem != "__init__")


def test_importing_the_core_loads_nothing_of_the_testbed():
    """``import hfa_marl`` and every core module ``hfa_marl.<x>`` (a file in
    hfa_marl/) leave hfa_marl.envs and hfa_marl.analysis unloaded: the core is
    domain-free, the foraging world and the evaluation are extras on top."""
    modules = core_modules()
    assert {"model", "library", "runtime", "cli"} <= set(modules)
    code = (
        "import importlib, json, sys\n"
        "import hfa_marl\n"
        "loaded = {'hfa_marl': sorted(m for m in sys.modules\n"
        f"                             if m.startswith({TESTBED!r}))}}\n"
        f"for name in {modules!r}:\n"
        "    importlib.import_module('hfa_marl.' + name)\n"
        "    loaded[name] = sorted(m for m in sys.modules\n"
        f"                          if m.startswith({TESTBED!r}))\n"
        "print(json.dumps(loaded))\n"
    )
    loaded = json.loads(run_python(code, cwd=REPO))
    assert set(loaded) == {"hfa_marl", *modules}
    assert {k: v for k, v in loaded.items() if v} == {}


def find_testbed_imports(path: Path) -> list[tuple[int, str, bool]]:
    """(line, module, inside a function) of every import of hfa_marl.envs or
    hfa_marl.analysis (or of anything under them) in a core file."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    found: list[tuple[int, str, bool]] = []

    def named(module: str) -> bool:
        return any(module == t or module.startswith(t + ".") for t in TESTBED)

    def visit(node: ast.AST, in_function: bool) -> None:
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda):
            in_function = True
        targets: list[str] = []
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative: from .envs import x, from . import envs
                base = "hfa_marl" + ("." + base if base else "")
            targets = [base] + [f"{base}.{a.name}" for a in node.names]
        elif (
            isinstance(node, ast.Call)
            and (
                (isinstance(node.func, ast.Attribute)
                 and node.func.attr == "import_module")
                or (isinstance(node.func, ast.Name)
                    and node.func.id in {"__import__", "import_module"})
            )
            and node.args
            and isinstance(node.args[0], ast.Constant)
            and isinstance(node.args[0].value, str)
        ):
            targets = [node.args[0].value]
        for t in targets:
            if named(t):
                found.append((node.lineno, t, in_function))
                break
        for child in ast.iter_child_nodes(node):
            visit(child, in_function)

    visit(tree, False)
    return found


def test_no_core_file_imports_the_testbed_at_module_level():
    """The rule, checked on the source of every file in hfa_marl/:

    - no import of hfa_marl.envs or hfa_marl.analysis (``import``, ``from ...
      import``, relative forms, ``importlib.import_module``/``__import__`` of a
      constant name) outside a function body: not at the top level, nor in a class
      body, nor under ``if``/``try`` (``if TYPE_CHECKING:`` included: the core does
      not even name the testbed's types);
    - inside a function, only in cli.py, the command line, which imports the testbed
      when a command that needs it runs.
    """
    files = sorted(PACKAGE.glob("*.py"))
    assert len(files) == len(core_modules()) + 1
    wrong = []
    for path in files:
        for line, module, in_function in find_testbed_imports(path):
            if not in_function or path.name not in LAZY_TESTBED_IMPORTS:
                where = "in a function" if in_function else "at module level"
                wrong.append(f"{path.name}:{line}: imports {module} {where}")
    assert wrong == []


def test_the_layering_check_sees_every_kind_of_import(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text(
        "import hfa_marl.envs.world\n"
        "from hfa_marl import analysis\n"
        "from .envs import foraging_v0\n"
        "from typing import TYPE_CHECKING\n"
        "if TYPE_CHECKING:\n"
        "    from hfa_marl.analysis.records import load_records\n"
        "class A:\n"
        "    from hfa_marl.envs import config\n"
        "def f():\n"
        "    import importlib\n"
        "    importlib.import_module('hfa_marl.analysis.plots')\n"
        "    from hfa_marl.environment import x\n"  # not the testbed: a prefix only
        "    from hfa_marl import model\n"
    )
    assert find_testbed_imports(bad) == [
        (1, "hfa_marl.envs.world", False),
        (2, "hfa_marl.analysis", False),
        (3, "hfa_marl.envs", False),
        (6, "hfa_marl.analysis.records", False),
        (8, "hfa_marl.envs", False),
        (11, "hfa_marl.analysis.plots", True),
    ]
    cli = find_testbed_imports(PACKAGE / "cli.py")
    assert cli and all(in_function for _, _, in_function in cli)


POOL = """
from hfa_marl.analysis.evaluate import default_executor, evaluate

if __name__ == "__main__":
    with default_executor(2) as pool:
        records = evaluate(["random"], n_agents=(2,), seeds=range(2), ticks=5,
                           executor=pool, progress=False)
    print(len(records))
"""


def test_a_process_pool_started_in_the_checkout_imports_the_installed_package(
    tmp_path,
):
    """README's main command, ``pip install . && hfa-marl demo``, runs in the
    repository and evaluates on a local process pool. A console script does not put
    the current directory on its path, but the pool's server process (``python -c``)
    does: its workers must still import the installed hfa_marl, whose hfa_marl.envs
    and hfa_marl.analysis the bare source folder hfa_marl/ lacks."""
    script = tmp_path / "pool.py"  # outside the checkout, as a console script is
    script.write_text(POOL)
    env = {k: v for k, v in os.environ.items() if k != "PYTHONSAFEPATH"}
    proc = subprocess.run(
        [sys.executable, str(script)], cwd=REPO, env=env, capture_output=True,
        text=True, timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["2"]


# ------------------------------------------------------------- names that are gone

NOT_PACKAGES = ["hfa_marl.tests", "hfa_marl.benchmarks", "hfa_marl.hfa_marl",
                "hfa_marl.docs", "hfa_marl.library.go-to"]


@pytest.mark.parametrize("name", NOT_PACKAGES)
def test_other_folders_of_the_repository_are_not_subpackages(name):
    with pytest.raises(ModuleNotFoundError):
        importlib.import_module(name)


def test_nor_are_they_for_a_python_started_in_the_checkout():
    """A bare ``python -c`` in the repository root imports the source folder
    hfa_marl/ (the current directory comes first on its path): the repository root
    must not become part of that package either."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONSAFEPATH"}
    code = (
        "import importlib, json\n"
        "out = {}\n"
        f"for name in {NOT_PACKAGES!r}:\n"
        "    try:\n"
        "        importlib.import_module(name)\n"
        "        out[name] = 'imported'\n"
        "    except ModuleNotFoundError:\n"
        "        out[name] = 'missing'\n"
        "print(json.dumps(out))\n"
    )
    got = json.loads(run_python(code, cwd=REPO, env=env))
    assert got == dict.fromkeys(NOT_PACKAGES, "missing")


def editable() -> bool:
    try:
        text = importlib.metadata.distribution("hfa-marl").read_text("direct_url.json")
    except importlib.metadata.PackageNotFoundError:
        return False
    return bool(json.loads(text or "{}").get("dir_info", {}).get("editable"))


@pytest.mark.skipif(not editable(), reason="needs pip install -e .")
@pytest.mark.parametrize("where", ["checkout", "elsewhere"])
def test_an_editable_install_imports_everything_from_anywhere(where, tmp_path):
    """Development works through ``pip install -e .``: setuptools' editable finder
    maps envs/, analysis/ and library/ into hfa_marl, in the checkout (where the
    source hfa_marl/ comes first on the path) and outside it."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONSAFEPATH"}
    cwd = REPO if where == "checkout" else tmp_path
    code = (
        "import json, hfa_marl.envs, hfa_marl.analysis.evaluate\n"
        "from hfa_marl.library import default_library_path\n"
        "print(json.dumps([hfa_marl.envs.__file__, str(default_library_path())]))\n"
    )
    envs, library = json.loads(run_python(code, cwd=cwd, env=env))
    assert Path(envs).resolve() == REPO / "envs" / "__init__.py"
    assert Path(library).resolve() == REPO / "library"
