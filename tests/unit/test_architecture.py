"""The code's shape, checked: who may import whom, and how long things may grow.

docs/architecture.md draws the layers; these tests hold the code to them. The import
graph counts every ``import`` statement in a module, those inside functions included
(a lazy import is still a dependency). A package's ``__init__`` importing its own
submodules is an edge like any other; the implicit import of a parent package when a
submodule is imported is not.
"""

from __future__ import annotations

import ast
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = ROOT / "pipeline"

MAX_FUNCTION_LINES = 120
MAX_MODULE_LINES = 800

#: The processing side: what turns a raw day into a report. None of it may depend on the
#: virtual lab (a lab without the simulator must be able to run it).
PROCESSING = (
    "pipeline.ingest",
    "pipeline.importers",
    "pipeline.reconstruct",
    "pipeline.identify",
    "pipeline.resimulate",
    "pipeline.loop_health",
    "pipeline.compare",
    "pipeline.report",
    "pipeline.validate",
    "pipeline.run",
    "pipeline.sweep",
)


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def _resolve(name: str, modules: dict[str, Path]) -> str | None:
    """The module of ``name`` (a module, or a name inside one), or None outside the package."""
    while name:
        if name in modules:
            return name
        name = name.rpartition(".")[0]
    return None


def _from_source(mod: str, path: Path, node: ast.ImportFrom) -> str:
    """The absolute module a ``from ... import`` of module ``mod`` (at ``path``) names."""
    if not node.level:
        return node.module or ""
    base = mod if path.name == "__init__.py" else mod.rpartition(".")[0]
    for _ in range(node.level - 1):
        base = base.rpartition(".")[0]
    return f"{base}.{node.module}" if node.module else base


def _imports(mod: str, path: Path, modules: dict[str, Path]) -> Iterator[tuple[str, int]]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                target = _resolve(alias.name, modules)
                if target:
                    yield target, node.lineno
        elif isinstance(node, ast.ImportFrom):
            source = _from_source(mod, path, node)
            if not source.startswith("pipeline"):
                continue
            for alias in node.names:
                target = _resolve(f"{source}.{alias.name}", modules)
                if target:
                    yield target, node.lineno


def import_graph() -> dict[str, dict[str, int]]:
    """module -> {imported module: first line}, for every module of the package."""
    modules = _modules()
    graph: dict[str, dict[str, int]] = {}
    for mod, path in modules.items():
        edges: dict[str, int] = {}
        for target, line in _imports(mod, path, modules):
            if target != mod:
                edges.setdefault(target, line)
        graph[mod] = edges
    return graph


def find_cycle(graph: dict[str, dict[str, int]]) -> list[str] | None:
    """One import cycle (a list of modules, first == last), or None."""
    state: dict[str, int] = {}  # 1 on the stack, 2 done
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph.get(node, {})):
            if state.get(nxt) == 1:
                return [*stack[stack.index(nxt) :], nxt]
            if nxt not in state and (cycle := visit(nxt)):
                return cycle
        stack.pop()
        state[node] = 2
        return None

    for start in sorted(graph):
        if start not in state and (cycle := visit(start)):
            return cycle
    return None


def _depends_on(graph: dict[str, dict[str, int]], mod: str, prefix: str) -> list[str]:
    return sorted(t for t in graph[mod] if t == prefix or t.startswith(prefix + "."))


def _in(mod: str, prefix: str) -> bool:
    return mod == prefix or mod.startswith(prefix + ".")


GRAPH = import_graph()


def test_the_graph_sees_lazy_imports() -> None:
    # pipeline/__init__ imports the run API; the run package imports the stages lazily
    # inside its jobs: both must be edges, or the cycle test could not fail.
    assert any(_in(t, "pipeline.run") for t in GRAPH["pipeline"])
    assert find_cycle({"a": {"b": 1}, "b": {"c": 1}, "c": {"a": 1}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b": 1}, "b": {}}) is None


def test_no_import_cycles() -> None:
    cycle = find_cycle(GRAPH)
    assert cycle is None, "import cycle: " + " -> ".join(cycle or [])


def test_config_and_errors_import_no_stage() -> None:
    assert GRAPH["pipeline.config"] == {}, GRAPH["pipeline.config"]
    assert GRAPH["pipeline.errors"] == {}, GRAPH["pipeline.errors"]


def test_nothing_imports_the_cli() -> None:
    importers = sorted(m for m, e in GRAPH.items() if "pipeline.cli" in e)
    assert importers == ["pipeline.__main__"]


def test_processing_does_not_depend_on_the_virtual_lab() -> None:
    bad = {
        m: _depends_on(GRAPH, m, "pipeline.lab")
        for m in GRAPH
        if any(_in(m, p) for p in PROCESSING) and _depends_on(GRAPH, m, "pipeline.lab")
    }
    assert bad == {}


def test_physics_and_formats_import_no_stage() -> None:
    lower = (
        "pipeline.physics",
        "pipeline.formats",
        "pipeline.data",
        "pipeline.flag_kinds",
        "pipeline.io",
        "pipeline.memory",
        "pipeline.response",
    )
    for m, edges in GRAPH.items():
        if any(_in(m, p) for p in lower):
            above = [t for t in edges if not any(_in(t, p) for p in (*lower, "pipeline.config"))]
            assert above == [], f"{m} imports {above}"


def test_only_validation_reads_truth() -> None:
    readers = sorted(m for m, e in GRAPH.items() if "pipeline.formats.truth" in e)
    assert all(_in(m, "pipeline.lab") or m == "pipeline.validate" for m in readers), readers
    assert "pipeline.validate" in readers


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def _private_uses(mod: str, path: Path, modules: dict[str, Path]) -> Iterator[str]:
    """Where ``mod`` uses a private name (``_x``) of another module of the package:
    ``from pipeline.x import _y``, or ``x._y`` on a module it imported. A private
    module (``_checks``) may be imported by the modules of its own package only."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    aliases: dict[str, str] = {}  # local name -> module of the package it is bound to

    def outside(target: str) -> bool:
        """A private part of ``target``'s path that ``mod`` is not inside."""
        parts = target.split(".")
        for i, part in enumerate(parts):
            if _private(part) and not _in(mod, ".".join(parts[:i])):
                return True
        return False

    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                target = _resolve(alias.name, modules)
                if target and alias.asname:
                    aliases[alias.asname] = target
                if target and outside(target):
                    yield f"{node.lineno}: import {alias.name}"
        elif isinstance(node, ast.ImportFrom):
            source = _from_source(mod, path, node)
            if not source.startswith("pipeline") or source == mod:
                continue
            if outside(source):
                yield f"{node.lineno}: from {source} import ..."
            for alias in node.names:
                full = f"{source}.{alias.name}"
                if full in modules:
                    aliases[alias.asname or alias.name] = full
                    if outside(full):
                        yield f"{node.lineno}: from {source} import {alias.name}"
                elif _private(alias.name):
                    yield f"{node.lineno}: from {source} import {alias.name}"
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and _private(node.attr):
            parts = []
            value: ast.expr = node.value
            while isinstance(value, ast.Attribute):
                parts.append(value.attr)
                value = value.value
            if isinstance(value, ast.Name) and value.id in aliases:
                owner = ".".join([aliases[value.id], *reversed(parts)])
                if owner in modules and owner != mod:
                    yield f"{node.lineno}: {owner}.{node.attr}"


def test_no_private_name_is_used_across_modules() -> None:
    """A helper one module shares with another is public in the module it belongs to:
    no ``from pipeline.x import _y``, no ``x._y`` of another module."""
    modules = _modules()
    bad = [
        f"{mod} line {use}"
        for mod, path in modules.items()
        for use in _private_uses(mod, path, modules)
    ]
    assert bad == []


def test_the_private_name_check_sees_both_forms(tmp_path: Path) -> None:
    modules = {"pipeline.a": tmp_path / "a.py", "pipeline.b": tmp_path / "b.py"}
    modules["pipeline.b"].write_text(
        "from pipeline.a import _x, y\nimport pipeline.a as a\na._z\n", encoding="utf-8"
    )
    uses = list(_private_uses("pipeline.b", modules["pipeline.b"], modules))
    assert uses == ["1: from pipeline.a import _x", "3: pipeline.a._z"]


def _functions(tree: ast.AST) -> Iterator[ast.FunctionDef | ast.AsyncFunctionDef]:
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            yield node


def test_functions_and_modules_stay_short() -> None:
    long_functions, long_modules = [], []
    for mod, path in _modules().items():
        text = path.read_text(encoding="utf-8")
        if (n := len(text.splitlines())) > MAX_MODULE_LINES:
            long_modules.append(f"{mod}: {n} lines")
        for fn in _functions(ast.parse(text)):
            first = min([fn.lineno, *(d.lineno for d in fn.decorator_list)])
            length = (fn.end_lineno or fn.lineno) - first + 1
            if length > MAX_FUNCTION_LINES:
                long_functions.append(f"{mod}.{fn.name}: {length} lines")
    assert long_modules == []
    assert long_functions == []


def _committed_text_files() -> list[Path]:
    try:
        out = subprocess.run(
            ["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True
        ).stdout
    except (OSError, subprocess.CalledProcessError):  # not a git checkout: scan the tree
        paths = [p for p in ROOT.rglob("*") if p.is_file() and ".venv" not in p.parts]
        paths = [p for p in paths if ".git" not in p.parts]
    else:
        paths = [ROOT / p for p in out.decode().split("\0") if p]
    keep = (".py", ".md", ".toml", ".json", ".html", ".csv", ".tex", ".txt", ".jinja", "")
    return [p for p in paths if p.suffix in keep and p.is_file()]


@pytest.mark.parametrize("marker", ["/work/", "/root/", "/home/", "/Users/"])
def test_no_absolute_machine_paths(marker: str) -> None:
    hits = []
    for p in _committed_text_files():
        try:
            text = p.read_text(encoding="utf-8")
        except UnicodeDecodeError:
            continue
        if marker in text and p.name != "test_architecture.py":
            hits.append(str(p.relative_to(ROOT)))
    assert hits == []


def test_document_references_exist() -> None:
    """Every ``docs/*.md`` named in the package, docs and README is a file of the project."""
    import re

    missing = set()
    for p in [*PACKAGE.rglob("*.py"), *(ROOT / "docs").glob("*.md"), ROOT / "README.md"]:
        for ref in re.findall(r"docs/[\w.-]+\.md", p.read_text(encoding="utf-8")):
            if not (ROOT / ref).is_file():
                missing.add(f"{p.relative_to(ROOT)}: {ref}")
        for ref in re.findall(r"\b(?:RAW_FORMAT|OUTPUTS|DESIGN)\.md\b", p.read_text("utf-8")):
            missing.add(f"{p.relative_to(ROOT)}: {ref} (not in the project)")
    assert sorted(missing) == []


#: The frame rig's modules (``[rig] kind = "frame"``): written independently of the
#: pipeline's model. They, and what they import, may not use the pipeline's simulation,
#: models, structure, loop or identification.
FRAME_RIG = (
    "pipeline.lab.frame_rig",
    "pipeline.lab.frame_plant",
    "pipeline.lab.frame_trial",
    "pipeline.lab.frame_truth",
    "pipeline.lab.servo",
    "pipeline.lab.table",
    "pipeline.lab.recording",
)
PIPELINE_MODEL = (
    "pipeline.physics.simulate",
    "pipeline.physics.models",
    "pipeline.physics.structure",
    "pipeline.physics.loop",
    "pipeline.identify",
)


def _reachable(graph: dict[str, dict[str, int]], start: str, stop: str) -> set[str]:
    """Modules reachable from ``start`` through the import graph, not past ``stop``."""
    seen, todo = set(), [start]
    while todo:
        mod = todo.pop()
        if mod in seen:
            continue
        seen.add(mod)
        if mod != stop:
            todo.extend(graph.get(mod, {}))
    return seen


def test_the_frame_rig_imports_none_of_the_pipelines_model() -> None:
    for mod in FRAME_RIG:
        assert mod in GRAPH, f"{mod} is not a module of the package"
        direct = [t for t in GRAPH[mod] if any(_in(t, p) for p in PIPELINE_MODEL)]
        assert direct == [], f"{mod} imports {direct}"
        reached = _reachable(GRAPH, mod, "")
        bad = sorted(
            t
            for t in reached
            if any(_in(t, p) for p in (*PIPELINE_MODEL, "pipeline.lab.rig", "pipeline.lab.trial"))
        )
        assert bad == [], f"{mod} reaches {bad}"
