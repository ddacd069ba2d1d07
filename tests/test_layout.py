"""The package layout's rules, read from the source with ``ast`` (README, "Architecture").

One layer per folder. The rules:

- no import cycle, between the layers (top-level packages and modules of ``quatgimbal``)
  nor between modules;
- the core (``quaternion``, ``kinematics``, ``trajectory``, ``servo``) imports no backend, no
  I/O layer and no CLI: nothing from ``sim``, ``dynamixel``, ``emulator``, ``control``,
  ``cli``, ``logs``, ``config`` or ``backends``;
- ``dynamixel`` (the host side) imports nothing from ``emulator`` (the servo side);
- ``control`` sees only the ``Gimbal`` interface: nothing from ``sim``, ``dynamixel``,
  ``emulator``, ``backends`` or ``cli``;
- only ``cli`` imports ``argparse`` or calls ``print``.

Every import counts, also one inside a function (a lazy import is still a dependency).
``check_layout`` is tested on small made-up trees too, so each rule is shown to fail.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
PACKAGE = "quatgimbal"
CORE = ("quaternion", "kinematics", "trajectory", "servo")
FORBIDDEN = {
    **{core: ("sim", "dynamixel", "emulator", "control", "cli", "logs", "config", "backends") for core in CORE},
    "dynamixel": ("emulator",),
    "control": ("sim", "dynamixel", "emulator", "backends", "cli"),
}
PRINTING_ALLOWED = ("cli",)


def module_name(root: Path, path: Path) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def imported_modules(name: str, is_package: bool, tree: ast.AST, known: set[str]) -> set[str]:
    """The modules of the package that ``tree`` (module ``name``) imports."""
    package = name if is_package else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                origin = ".".join(base + ([node.module] if node.module else []))
            else:
                origin = node.module or ""
            # "from pkg import sub" imports the submodule when there is one
            targets = [f"{origin}.{alias.name}" if f"{origin}.{alias.name}" in known else origin
                       for alias in node.names]
        else:
            continue
        for target in targets:
            while target and target not in known:
                target = target.rpartition(".")[0]
            if target and target != name:
                found.add(target)
    return found


def layer(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "(package)"


def read_tree(root: Path) -> dict[str, tuple[ast.AST, bool]]:
    return {module_name(root, p): (ast.parse(p.read_text(), str(p)), p.name == "__init__.py")
            for p in sorted((root / PACKAGE).rglob("*.py"))}


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of ``graph`` as a list of nodes (first repeated at the end), or None."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt):] + [nxt]
            if nxt not in state:
                cycle = visit(nxt)
                if cycle:
                    return cycle
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state:
            cycle = visit(node)
            if cycle:
                return cycle
    return None


def _prints(tree: ast.AST) -> list[int]:
    return [node.lineno for node in ast.walk(tree)
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "print"]


def check_layout(root: Path) -> list[str]:
    """Every violation of the rules in the tree under ``root`` (a ``src`` folder), in words."""
    modules = read_tree(root)
    known = set(modules)
    imports = {name: imported_modules(name, is_pkg, tree, known) for name, (tree, is_pkg) in modules.items()}
    problems = []
    # A package's __init__ importing its own submodules (its public face) is not a cycle.
    module_graph = {m: {t for t in targets if not (modules[m][1] and t.startswith(m + "."))}
                    for m, targets in imports.items()}
    cycle = find_cycle(module_graph)
    if cycle:
        problems.append("import cycle between modules: " + " -> ".join(cycle))
    layer_graph: dict[str, set[str]] = {}
    for m, targets in imports.items():
        layer_graph.setdefault(layer(m), set()).update(layer(t) for t in targets if layer(t) != layer(m))
    cycle = find_cycle(layer_graph)
    if cycle:
        problems.append("import cycle between layers: " + " -> ".join(cycle))
    for m, targets in sorted(imports.items()):
        for t in sorted(targets):
            if layer(t) in FORBIDDEN.get(layer(m), ()):
                problems.append(f"{m} imports {t}: the {layer(m)} layer must not import {layer(t)}")
    for m, (tree, _) in sorted(modules.items()):
        if layer(m) in PRINTING_ALLOWED:
            continue
        for node in ast.walk(tree):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            if "argparse" in names:
                problems.append(f"{m} imports argparse: only cli parses arguments")
        for line in _prints(tree):
            problems.append(f"{m}:{line} calls print: only cli prints")
    return problems


def test_the_package_keeps_the_layout():
    assert check_layout(SRC) == []


def test_the_core_and_the_cli_are_where_the_readme_says():
    modules = read_tree(SRC)
    for name in ("quatgimbal.quaternion", "quatgimbal.kinematics.chain", "quatgimbal.servo.model",
                 "quatgimbal.control.loop", "quatgimbal.cli.app", "quatgimbal.emulator.server",
                 "quatgimbal.dynamixel.bus", "quatgimbal.gimbal", "quatgimbal.backends"):
        assert name in modules


def _write(root: Path, files: dict[str, str]) -> Path:
    for rel, text in {"quatgimbal/__init__.py": "", **files}.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return root


@pytest.mark.parametrize("files, expected", [
    ({"quatgimbal/kinematics/__init__.py": "", "quatgimbal/sim/__init__.py": "",
      "quatgimbal/kinematics/chain.py": "def f():\n    from ..sim import backend\n",
      "quatgimbal/sim/backend.py": ""},
     "quatgimbal.kinematics.chain imports quatgimbal.sim.backend: the kinematics layer must not import sim"),
    ({"quatgimbal/dynamixel/__init__.py": "from quatgimbal.emulator import server\n",
      "quatgimbal/emulator/__init__.py": "", "quatgimbal/emulator/server.py": ""},
     "quatgimbal.dynamixel imports quatgimbal.emulator.server: the dynamixel layer must not import emulator"),
    ({"quatgimbal/control/__init__.py": "", "quatgimbal/control/loop.py": "from .. import backends\n",
      "quatgimbal/backends.py": ""},
     "quatgimbal.control.loop imports quatgimbal.backends: the control layer must not import backends"),
    ({"quatgimbal/control/__init__.py": "", "quatgimbal/control/loop.py": "print('hello')\n"},
     "quatgimbal.control.loop:1 calls print: only cli prints"),
    ({"quatgimbal/logs/__init__.py": "import argparse\n"},
     "quatgimbal.logs imports argparse: only cli parses arguments"),
    ({"quatgimbal/a.py": "from . import b\n", "quatgimbal/b.py": "from . import a\n"},
     "import cycle between modules: quatgimbal.a -> quatgimbal.b -> quatgimbal.a"),
    ({"quatgimbal/gimbal.py": "def f():\n    from .sim import backend\n", "quatgimbal/sim/__init__.py": "",
      "quatgimbal/sim/backend.py": "from ..gimbal import f\n"},
     "import cycle between modules: quatgimbal.gimbal -> quatgimbal.sim.backend -> quatgimbal.gimbal"),
])
def test_a_forbidden_import_is_reported(tmp_path, files, expected):
    assert expected in check_layout(_write(tmp_path, files))


def test_a_layer_cycle_through_different_modules_is_reported(tmp_path):
    root = _write(tmp_path, {"quatgimbal/logs/__init__.py": "", "quatgimbal/logs/a.py": "from ..control import b\n",
                             "quatgimbal/control/__init__.py": "",
                             "quatgimbal/control/b.py": "", "quatgimbal/control/c.py": "from ..logs import d\n",
                             "quatgimbal/logs/d.py": ""})
    assert "import cycle between layers: control -> logs -> control" in check_layout(root)


def test_the_checker_accepts_a_clean_tree(tmp_path):
    root = _write(tmp_path, {"quatgimbal/cli/__init__.py": "import argparse\nprint('ok')\n",
                             "quatgimbal/control/__init__.py": "from .. import gimbal\n", "quatgimbal/gimbal.py": ""})
    assert check_layout(root) == []
