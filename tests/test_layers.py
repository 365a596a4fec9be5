"""Imports run one way: the layer rule of ``docs/architecture.md``, read from the source.

Every module of every package folder is parsed (``ast``, nothing imported) and each import of
a ``seatwin`` module, at module level or inside a function, becomes an arrow between layers::

    components -> assembly -> models -> applications -> cli

(an arrow ``A -> B`` means B may import A). The applications may use each other only as
:data:`APPLICATIONS` lists (an acyclic graph: each uses only the ones listed before it). On top
of the layers: no import circle between modules (also inside one package), and no package
reaching into another package's private names (``_name`` imported, or ``obj._attr`` read where
``_attr`` is a private attribute another package sets on ``self``). Imports inside an ``if
TYPE_CHECKING:`` block are for type checkers only and do not count.

The known exceptions are in :data:`ALLOWED`, each with its owner and the reason, so it can be
removed when its code is fixed; an exception that no longer occurs fails the test too.
"""

from __future__ import annotations

import ast
import functools
import tomllib
from dataclasses import dataclass
from pathlib import Path

import networkx as nx
import pytest

ROOT = Path(__file__).resolve().parents[1]

#: layer of each package folder: a module may import from its own layer's package and lower
#: layers only (applications: see APPLICATIONS)
LAYERS = {
    "components": 0,
    "assembly": 1,
    "models": 2,
    "studies": 3,
    "calibration": 3,
    "trust": 3,
    "scenarios": 3,
    "diagnosis": 3,
    "discovery": 3,
    "cli": 4,
}

#: the applications, and which other applications each may import (each only from the ones
#: before it, so the graph has no circle): the batch runner carries everything, calibration
#: runs on it, trust validates (and may recalibrate), scenarios generate datasets, diagnosis
#: learns from scenarios, discovery may use them all
APPLICATIONS = {
    "studies": (),
    "calibration": ("studies",),
    "trust": ("studies", "calibration"),
    "scenarios": ("studies", "calibration", "trust"),
    "diagnosis": ("studies", "calibration", "trust", "scenarios"),
    "discovery": ("studies", "calibration", "trust", "scenarios", "diagnosis"),
}

#: known exceptions: (importing module, imported module or private name) -> (owner, reason).
#: Keep these narrow (one arrow each) and delete a line when its code is fixed.
ALLOWED: dict[tuple[str, str], tuple[str, str]] = {}

#: package pairs (reader, owner) where reading the owner's private attributes is the design:
#: the flattener and the system graph are the component base's one consumer and read its
#: declaration tables (``_children``, ``_ports``, ``_parameters``, ...) directly; the public
#: properties of Component return copies
SHARED_INTERNALS = {("assembly", "components")}


@dataclass(frozen=True)
class Arrow:
    """``importer`` imports ``target`` (a module, or ``module.name`` for a from-import)."""

    importer: str
    target: str
    where: str  # file:line

    def __str__(self) -> str:
        return f"{self.where}: {self.importer} imports {self.target}"


def package_folders(root: Path = ROOT) -> dict[str, str]:
    """{package name: folder} from pyproject.toml (``seatwin`` is the ``cli`` folder)."""
    cfg = tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"]
    return dict(cfg["package-dir"])


def module_name(path: Path, folder: Path, package: str) -> str:
    parts = list(path.relative_to(folder).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join([package, *parts])


def layer_of(module: str, packages: dict[str, str]) -> str:
    """The package folder a module lives in (``cli`` for the root package's modules)."""
    best = max((p for p in packages if module == p or module.startswith(p + ".")), key=len)
    return packages[best]


def _private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__")


class Scan(ast.NodeVisitor):
    """One pass over a module: its imports (outside ``if TYPE_CHECKING:``), the private
    attributes its classes set on ``self`` and the private attributes it reads on other
    objects."""

    def __init__(self, source: str):
        self.imports: list[tuple[ast.Import | ast.ImportFrom, int]] = []
        self.sets: dict[str, set[str]] = {}  # class name ("" for the module) -> attributes
        self.reads: list[tuple[str, int]] = []
        self._classes: list[str] = []
        self.visit(ast.parse(source))

    def visit_If(self, node: ast.If) -> None:
        test = node.test
        name = test.id if isinstance(test, ast.Name) else getattr(test, "attr", None)
        if name == "TYPE_CHECKING":  # typing only: not run
            for child in node.orelse:
                self.visit(child)
            return
        self.generic_visit(node)

    def visit_ClassDef(self, node: ast.ClassDef) -> None:
        self._classes.append(node.name)
        self.generic_visit(node)
        self._classes.pop()

    def visit_Import(self, node: ast.Import) -> None:
        self.imports.append((node, node.lineno))

    def visit_ImportFrom(self, node: ast.ImportFrom) -> None:
        self.imports.append((node, node.lineno))

    def _target(self, t: ast.AST) -> None:
        if isinstance(t, ast.Attribute) and isinstance(t.value, ast.Name):
            if t.value.id == "self" and _private(t.attr):
                for cls in {"", *self._classes[-1:]}:
                    self.sets.setdefault(cls, set()).add(t.attr)

    def visit_Assign(self, node: ast.Assign) -> None:
        for t in node.targets:
            self._target(t)
        self.generic_visit(node)

    def visit_AnnAssign(self, node: ast.AnnAssign) -> None:
        self._target(node.target)
        self.generic_visit(node)

    def visit_AugAssign(self, node: ast.AugAssign) -> None:
        self._target(node.target)
        self.generic_visit(node)

    def visit_Attribute(self, node: ast.Attribute) -> None:
        if _private(node.attr) and not (
            isinstance(node.value, ast.Name) and node.value.id in ("self", "cls")
        ):
            self.reads.append((node.attr, node.lineno))
        self.generic_visit(node)


@functools.cache
def scan(source: str) -> Scan:
    return Scan(source)


def read_arrows(source: str, module: str, is_package: bool, where: str) -> list[Arrow]:
    """The seatwin imports of one module's source (relative imports resolved)."""
    out = []
    for node, line in scan(source).imports:
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        else:
            if node.level:
                base = module.split(".") if is_package else module.split(".")[:-1]
                base = base[: len(base) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            targets = [f"{mod}.{a.name}" for a in node.names]
        for t in targets:
            if t == "seatwin" or t.startswith("seatwin."):
                out.append(Arrow(module, t, f"{where}:{line}"))
    return out


def private_attributes(source: str) -> set[str]:
    """Private attributes a module sets on ``self`` (``self._x = ...``)."""
    return set(scan(source).sets.get("", set()))


def attribute_reads(source: str) -> list[tuple[str, int]]:
    """``(attr, line)`` of private attributes read on anything but ``self``/``cls``."""
    return list(scan(source).reads)


@dataclass
class Source:
    module: str
    folder: str  # package folder = layer name
    path: Path
    text: str


def read_sources(root: Path = ROOT) -> list[Source]:
    packages = package_folders(root)
    out = []
    for package, folder in packages.items():
        base = root / folder
        for path in sorted(base.rglob("*.py")):
            module = module_name(path, base, package)
            if layer_of(module, packages) != folder:
                continue
            out.append(Source(module, folder, path, path.read_text()))
    return out


def _module_of(target: str, modules: set[str]) -> str | None:
    """The module a target names (``pkg.mod.name`` -> ``pkg.mod`` when that is a module)."""
    while target:
        if target in modules:
            return target
        target = target.rpartition(".")[0]
    return None


def violations(
    root: Path = ROOT, allowed: dict | None = None
) -> tuple[list[str], set[tuple[str, str]]]:
    """Every broken rule as a line of text, and the ``allowed`` keys (default
    :data:`ALLOWED`) that were used."""
    allowed = ALLOWED if allowed is None else allowed
    sources = read_sources(root)
    modules = {s.module for s in sources}
    folder_of = {s.module: s.folder for s in sources}
    used: set[tuple[str, str]] = set()
    problems: list[str] = []
    graph = nx.DiGraph()
    owners: dict[str, set[str]] = {}  # private attribute -> folders that set it on self
    for s in sources:
        for attr in private_attributes(s.text):
            owners.setdefault(attr, set()).add(s.folder)
    classes = _classes_setting(sources)
    for s in sources:
        rel = s.path.relative_to(root)
        arrows = read_arrows(s.text, s.module, s.path.name == "__init__.py", str(rel))
        for a in arrows:
            target_mod = _module_of(a.target, modules)
            if target_mod is None:
                problems.append(f"{a}: no such seatwin module")
                continue
            if target_mod != s.module:
                graph.add_edge(s.module, target_mod, where=a.where)
            src, dst = s.folder, folder_of[target_mod]
            name = a.target.rpartition(".")[2] if a.target != target_mod else ""
            key = (s.module, a.target)
            if not _allowed_arrow(src, dst):
                if key in allowed:
                    used.add(key)
                else:
                    problems.append(f"{a}: {src} may not import from {dst} ({_rule(src)})")
            if src != dst and name.startswith("_") and not name.startswith("__"):
                if key in allowed:
                    used.add(key)
                else:
                    problems.append(f"{a}: private name {name!r} of another package")
        for attr, line in attribute_reads(s.text):
            others = owners.get(attr, set()) - {s.folder}
            others -= {o for r, o in SHARED_INTERNALS if r == s.folder}
            if others and s.folder not in owners.get(attr, set()):
                for cls in sorted(classes.get(attr, ())):
                    key = (s.module, f"{cls}.{attr}")
                    if key in allowed:
                        used.add(key)
                        break
                else:
                    problems.append(
                        f"{rel}:{line}: {s.module} reads {attr!r}, a private attribute of "
                        f"{', '.join(sorted(others))}"
                    )
    for cycle in nx.simple_cycles(graph):
        edges = zip(cycle, cycle[1:] + cycle[:1], strict=True)
        path = " -> ".join(f"{a} ({graph.edges[a, b]['where']})" for a, b in edges)
        problems.append(f"import circle: {path} -> {cycle[0]}")
    return problems, used


def _classes_setting(sources: list[Source]) -> dict[str, set[str]]:
    """private attribute -> {"module.Class"} of the classes whose methods set it on self."""
    out: dict[str, set[str]] = {}
    for s in sources:
        for cls, attrs in scan(s.text).sets.items():
            if cls:
                for attr in attrs:
                    out.setdefault(attr, set()).add(f"{s.module}.{cls}")
    return out


def _allowed_arrow(src: str, dst: str) -> bool:
    if src == dst:
        return True
    if LAYERS[dst] < LAYERS[src]:
        return True
    if LAYERS[src] == LAYERS[dst] == 3:
        return dst in APPLICATIONS[src]
    return False


def _rule(src: str) -> str:
    if src in APPLICATIONS:
        lower = [k for k, v in LAYERS.items() if v < LAYERS[src]]
        return f"{src} uses {', '.join(lower + list(APPLICATIONS[src])) or 'nothing'}"
    lower = [k for k, v in LAYERS.items() if v < LAYERS[src]]
    return f"{src} uses {', '.join(lower) or 'no other package'}"


def test_every_package_folder_has_a_layer():
    folders = set(package_folders().values())
    assert folders == set(LAYERS), "give each package folder a layer in LAYERS"
    assert set(APPLICATIONS) == {k for k, v in LAYERS.items() if v == 3}


def test_the_applications_use_each_other_without_circles():
    graph = nx.DiGraph([(a, b) for a, uses in APPLICATIONS.items() for b in uses])
    assert nx.is_directed_acyclic_graph(graph)


def test_imports_run_one_way():
    problems, used = violations()
    assert not problems, "imports against the layer rule:\n" + "\n".join(problems)
    stale = set(ALLOWED) - used
    assert not stale, f"ALLOWED lists exceptions that no longer occur; remove them: {stale}"


def _tree(tmp_path: Path, files: dict[str, str]) -> Path:
    """A copy of the project's package table with the given files."""
    (tmp_path / "pyproject.toml").write_text((ROOT / "pyproject.toml").read_text())
    for folder in LAYERS:
        (tmp_path / folder).mkdir()
        (tmp_path / folder / "__init__.py").write_text("")
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    return tmp_path


@pytest.mark.parametrize(
    ("files", "expected"),
    [
        # a component importing the graph builder (the arrow once found in components/fluid)
        (
            {
                "assembly/system.py": "class System:\n    pass\n",
                "components/pipe.py": "from seatwin.assembly.system import System\n",
            },
            "may not",
        ),
        # the same inside a function body
        (
            {"models/x.py": "", "assembly/late.py": "def f():\n    import seatwin.models.x\n"},
            "may not",
        ),
        # an application importing the command line
        ({"cli/cli.py": "", "trust/x.py": "from seatwin.cli import main\n"}, "may not"),
        # an application a later one in APPLICATIONS
        ({"diagnosis/x.py": "", "studies/y.py": "from seatwin.diagnosis import x\n"}, "may not"),
        # a circle inside one package
        ({"assembly/a.py": "from . import b\n", "assembly/b.py": "from .a import f\n"}, "circle"),
        # a private name of another package
        ({"assembly/a.py": "", "models/m.py": "from seatwin.assembly.a import _f\n"}, "private"),
        (
            {
                "assembly/a.py": "class A:\n    def __init__(self):\n        self._idx = {}\n",
                "models/m.py": "def f(a):\n    return a._idx\n",
            },
            "private attribute",
        ),
    ],
)
def test_the_check_fails_on_a_planted_back_arrow(tmp_path, files, expected):
    problems, _ = violations(_tree(tmp_path, files), allowed={})
    assert any(expected in p for p in problems), problems


def test_the_check_accepts_the_allowed_directions(tmp_path):
    files = {
        "assembly/a.py": "from seatwin.components.base import Component\n",
        "models/m.py": "from seatwin.assembly import a\n",
        "calibration/c.py": "from seatwin.studies import runner\n",
        "studies/runner.py": "from seatwin.models import m\n",
        "cli/x_commands.py": "from seatwin.calibration import c\n",
        "trust/t.py": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
        "    from seatwin.cli import x_commands\n",
    }
    problems, _ = violations(_tree(tmp_path, files), allowed={})
    assert problems == []


def test_an_allowed_exception_covers_exactly_its_arrow(tmp_path):
    files = {
        "assembly/a.py": "",
        "models/m.py": "from seatwin.assembly.a import _f\n",
        "models/n.py": "from seatwin.assembly.a import _g\n",
    }
    key = ("seatwin.models.m", "seatwin.assembly.a._f")
    problems, used = violations(_tree(tmp_path, files), allowed={key: ("owner", "reason")})
    # m's arrow is allowed and reported as used (so a stale entry is noticed); n's is not
    assert used == {key}
    assert len(problems) == 1 and "'_g'" in problems[0]
