"""Layout checks: the public names resolve to functions, every module imports on its own, the top-level
import graph of mfid/ has no cycle, and public functions document their parameters."""

from __future__ import annotations

import ast
import importlib
import inspect
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "mfid"


def _modules() -> list[str]:
    names = []
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(ROOT).with_suffix("").parts
        names.append(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    return names


def test_identify_is_the_function_after_validate():
    """`mfid.validate` used to import the submodule mfid.identify, which then shadowed the function."""
    code = "import mfid; mfid.validate; assert callable(mfid.identify), mfid.identify"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr


#: a fork server: third-party libraries imported once, then each mfid module imported in a forked child that
#: starts with no mfid module loaded (an import cycle inside mfid shows the same as in a fresh interpreter)
_FORK_SERVER = r"""
import os, sys, traceback
import numpy, scipy.linalg, scipy.signal, scipy.optimize, pandas, pyarrow.parquet, numba, pinocchio, cvxpy
import matplotlib
matplotlib.use("Agg")
assert not [m for m in sys.modules if m == "mfid" or m.startswith("mfid.")]
bad = []
for name in sys.argv[1:]:
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:
        os.close(read)
        try:
            __import__(name)
            code = 0
        except BaseException:
            os.write(write, traceback.format_exc().strip().splitlines()[-1].encode()[:2000])
            code = 1
        os._exit(code)
    os.close(write)
    with os.fdopen(read, "rb") as f:
        message = f.read().decode(errors="replace")
    _, status = os.waitpid(pid, 0)
    if status:
        bad.append(f"{name}: {message or 'exit status %d' % status}")
print("\n".join(bad))
sys.exit(1 if bad else 0)
"""


@pytest.mark.skipif(not hasattr(__import__("os"), "fork"), reason="needs os.fork")
def test_every_module_imports_alone():
    """Each module imported alone, in a process where no other mfid module is loaded yet (an import cycle
    shows up as an ImportError in one of them): forked children of one interpreter that has the third-party
    libraries loaded, which is what made one fresh interpreter per module slow."""
    modules = [m for m in _modules() if m != "mfid.__main__"]  # runs the CLI
    r = subprocess.run([sys.executable, "-c", _FORK_SERVER, *modules], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stdout + r.stderr[-3000:]


def test_the_import_check_sees_a_failing_module(tmp_path):
    """The fork server reports a module that cannot be imported (the check can fail)."""
    (tmp_path / "broken_mod.py").write_text("import mfid.no_such_module\n")
    r = subprocess.run([sys.executable, "-c", "import sys; sys.path.insert(0, %r)\n" % str(tmp_path) + _FORK_SERVER,
                        "mfid.split", "broken_mod"], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 1 and "broken_mod" in r.stdout and "mfid.split" not in r.stdout


def _top_level_imports(path: Path, module: str) -> set[str]:
    """mfid modules imported at module level (not inside functions) by the file at ``path``: for
    ``from pkg import name``, ``pkg.name`` (mapped back to ``pkg`` by the caller when it is no module)."""
    tree = ast.parse(path.read_text())
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found = set()
    for node in tree.body:
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.startswith("mfid")}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(package.split(".")[: len(package.split(".")) - node.level + 1] + ([base] if base else []))
            if base.startswith("mfid"):  # `from pkg import sub` needs only pkg.sub; `from pkg import name`, pkg
                found |= {f"{base}.{a.name}" for a in node.names}
    return found


def test_import_graph_is_acyclic():
    modules = set(_modules())
    graph = {}
    for m in modules:
        path = PACKAGE.parent / (m.replace(".", "/") + ".py")
        if not path.exists():
            path = PACKAGE.parent / m.replace(".", "/") / "__init__.py"
        edges = set()
        for target in _top_level_imports(path, m):
            while target and target not in modules:  # `from pkg import name`: name is not a module
                target = target.rpartition(".")[0]
            if target and target != m:
                edges.add(target)
        graph[m] = edges
    state, stack = {}, []

    def visit(m):
        state[m] = "open"
        stack.append(m)
        for t in sorted(graph[m]):
            if state.get(t) == "open":
                cycle = stack[stack.index(t):] + [t]
                pytest.fail("import cycle: " + " -> ".join(cycle))
            if t not in state:
                visit(t)
        stack.pop()
        state[m] = "done"

    for m in sorted(graph):
        if m not in state:
            visit(m)


def _public_callables():
    """Every module of the package (found by walking it, so a new module is checked without a list to keep
    up to date) and every name in its ``__all__`` that is a function or class defined in mfid."""
    import pkgutil

    import mfid

    names = ["mfid"] + [m.name for m in pkgutil.walk_packages(mfid.__path__, "mfid.") if m.name != "mfid.__main__"]
    for name in sorted(names):
        module = importlib.import_module(name)
        for attr in getattr(module, "__all__", []):
            obj = getattr(module, attr)
            if (inspect.isfunction(obj) or inspect.isclass(obj)) and obj.__module__.startswith("mfid"):
                yield f"{name}.{attr}", obj


@pytest.mark.parametrize("name,obj", list(_public_callables()), ids=lambda x: x if isinstance(x, str) else "")
def test_public_parameters_are_documented(name, obj):
    """Every parameter of a public function or class (a dataclass's fields) appears by name in its docstring
    (python-control's docstring test, simplified: the name as a word in the text); no module is exempt."""
    doc = inspect.getdoc(obj) or ""
    assert doc, f"{name} has no docstring"
    if inspect.isclass(obj):
        owner = next(c for c in obj.__mro__ if "__init__" in vars(c) or "__new__" in vars(c))
        if not owner.__module__.startswith("mfid"):
            return  # the constructor is inherited from outside mfid (argparse, Exception): documented there
    target = obj.__init__ if inspect.isclass(obj) and "__init__" in vars(obj) else obj
    try:
        params = inspect.signature(target).parameters
    except (TypeError, ValueError):
        return
    missing = [p for p in params if p not in ("self", "cls") and p not in doc.replace("*", " ").split()
               and f"{p} " not in doc and f"{p}:" not in doc and f"``{p}``" not in doc and f"{p}," not in doc]
    assert not missing, f"{name}: parameters {missing} are not documented"
