"""The import graph, read with `ast` from the source: which part of the package may import which.

The tables below are the rules (docs quote them); a test fails on any import they do not allow, on a
cycle inside `reflexdsl.lang`, on an import of `reflexdsl` modules from inside a function in lang, and on any
file importing `envs.`/`agents.` by folder name (they install as `reflexdsl.envs`/`reflexdsl.agents`).
Relative imports are resolved; `if TYPE_CHECKING:` imports count like any other.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
# source folders → the package they install as (envs/ and agents/ are mapped by pyproject's package-dir)
SOURCES = {"reflexdsl": "reflexdsl", "envs": "reflexdsl.envs", "agents": "reflexdsl.agents"}

# ---- the package's rooms (a module belongs to the longest prefix that matches) ----------------------
ROOMS = {
    "reflexdsl": "public",  # reflexdsl/__init__.py: the lazily exported public API
    "reflexdsl.errors": "core", "reflexdsl.fileio": "core", "reflexdsl.trajectory": "core", "reflexdsl.limits": "core",
    "reflexdsl.resources": "core", "reflexdsl.bodyfile": "core",
    "reflexdsl.lang": "lang",
    "reflexdsl.envs": "envs",
    "reflexdsl.agents": "agents",
    "reflexdsl.optimize": "optimize",
    "reflexdsl.analysis": "analysis",
    "reflexdsl.bench": "bench",
    "reflexdsl.protocol": "protocol",
    "reflexdsl.commands": "commands",
    "reflexdsl.cli": "cli", "reflexdsl.__main__": "cli",
}
# room → the rooms it may import (its own room always)
MAY_IMPORT = {
    "core": set(),
    "public": {"lang"},
    "lang": {"core"},
    "envs": {"core", "public", "lang-public"},  # lang only through the public API (reflexdsl._EXPORTS)
    "agents": {"core", "public", "lang", "envs"},
    "analysis": {"core", "public", "lang"},
    "optimize": {"core", "public", "lang", "envs", "agents", "analysis"},
    "bench": {"core", "public", "lang", "envs", "agents"},
    "protocol": {"core", "public", "lang", "envs", "agents", "analysis"},
    "commands": {"core", "public", "lang", "envs", "agents", "analysis", "optimize", "bench", "protocol"},
    "cli": {"core", "public", "commands"},
}

# ---- inside reflexdsl.lang: the pipeline's layers ---------------------------------------------------
LANG_LAYERS = {
    "reflexdsl.lang": "package", "reflexdsl.lang.diagnostics": "diagnostics", "reflexdsl.lang.model": "model",
    "reflexdsl.lang.frontend": "frontend", "reflexdsl.lang.checks": "checks", "reflexdsl.lang.passes": "passes",
    "reflexdsl.lang.backend": "backend", "reflexdsl.lang.tools": "tools", "reflexdsl.lang.api": "api",
    "reflexdsl.lang.bench": "bench",  # `reflexdsl bench kernel`, on its way out of lang
}
LANG_MAY_IMPORT = {
    "package": set(),
    "diagnostics": set(),
    "model": {"diagnostics"},
    "frontend": {"diagnostics", "model"},
    "checks": {"diagnostics", "model", "frontend"},  # frontend: the grammar's reserved words
    "passes": {"diagnostics", "model"},
    "backend": {"diagnostics", "model", "passes"},
    "tools": {"diagnostics", "model", "frontend", "passes", "backend"},
    "api": {"diagnostics", "model", "frontend", "checks", "passes", "backend"},
    "bench": {"api", "backend"},
}
# only these may import reflexdsl.commands (tests of the commands aside)
COMMAND_IMPORTERS = {"commands", "cli"}


def _module_of(path: Path) -> tuple[str, bool]:
    rel = path.relative_to(REPO)
    parts = list(rel.with_suffix("").parts[1:])
    is_package = parts[-1:] == ["__init__"]
    if is_package:
        parts = parts[:-1]
    return ".".join([SOURCES[rel.parts[0]], *parts]), is_package


def _imports(path: Path, module: str | None = None, is_package: bool = False):
    """(imported module, line, whether inside a function) for each import statement of a file."""
    tree = ast.parse(path.read_text(), str(path))
    in_function: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            in_function |= {id(n) for n in ast.walk(node) if n is not node}
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, node.lineno, id(node) in in_function
        elif isinstance(node, ast.ImportFrom):
            if node.level and module is not None:
                base = module.split(".") if is_package else module.split(".")[:-1]
                base = base[:len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            yield target, node.lineno, id(node) in in_function
            for alias in node.names:  # `from reflexdsl.lang import api` imports reflexdsl.lang.api
                yield f"{target}.{alias.name}", node.lineno, id(node) in in_function


def _longest(table: dict[str, str], module: str) -> str | None:
    best = None
    for prefix in table:
        if (module == prefix or module.startswith(prefix + ".")) and (best is None or len(prefix) > len(best)):
            best = prefix
    if best is None or (best == "reflexdsl" and module != "reflexdsl"):  # the root names itself only
        return None
    return table[best]


def _package_files():
    for folder in SOURCES:
        yield from sorted((REPO / folder).rglob("*.py"))


GRAPH = {}
for _path in _package_files():
    _module, _is_package = _module_of(_path)
    GRAPH[_module] = (_path, list(_imports(_path, _module, _is_package)))


def _public_modules() -> set[str]:
    """The lang modules behind reflexdsl's public names."""
    tree = ast.parse((REPO / "reflexdsl" / "__init__.py").read_text())
    for node in tree.body:
        if isinstance(node, ast.AnnAssign | ast.Assign) and "_EXPORTS" in ast.unparse(node).split("=")[0]:
            return set(ast.literal_eval(node.value).values())
    raise AssertionError("reflexdsl/__init__.py has no _EXPORTS table")


def _known(target: str) -> bool:
    """An import of a module (or a name in it) that is part of the package."""
    return any(target == m or target.startswith(m + ".") or m.startswith(target + ".") for m in GRAPH) \
        or target in GRAPH


def test_rooms_import_only_what_they_may():
    public = _public_modules()
    problems = []
    for module, (path, imports) in GRAPH.items():
        room = _longest(ROOMS, module)
        assert room is not None, f"{module} is in no room: add it to ROOMS"
        for target, line, _local in imports:
            if not target.startswith("reflexdsl") or not _known(target):
                continue
            other = _longest(ROOMS, target)
            if other is None or other == room or other in MAY_IMPORT[room]:
                continue
            if other == "lang" and "lang-public" in MAY_IMPORT[room] and (
                    target in public or any(target.startswith(m + ".") for m in public)):
                continue
            problems.append(f"{path.relative_to(REPO)}:{line}: {room} imports {target} ({other})")
    assert problems == [], "\n".join(problems)


def test_only_the_cli_imports_commands():
    bad = [f"{path.relative_to(REPO)}:{line}: {target}" for module, (path, imports) in GRAPH.items()
           for target, line, _local in imports
           if target.startswith("reflexdsl.commands") and _longest(ROOMS, module) not in COMMAND_IMPORTERS]
    assert bad == [], "\n".join(bad)


def _lang_edges() -> dict[str, set[str]]:
    edges = {}
    for module, (_path, imports) in GRAPH.items():
        if module.startswith("reflexdsl.lang"):
            edges[module] = {t for t, _line, _local in imports if t in GRAPH and t.startswith("reflexdsl.lang")
                             and t != module}
    return edges


def test_lang_layers():
    problems = []
    for module, targets in _lang_edges().items():
        layer = _longest(LANG_LAYERS, module)
        assert layer is not None, f"{module} is in no layer: add it to LANG_LAYERS"
        for target in targets:
            other = _longest(LANG_LAYERS, target)
            if other != layer and other not in LANG_MAY_IMPORT[layer] and other != "package":
                problems.append(f"{module} ({layer}) imports {target} ({other})")
    assert problems == [], "\n".join(problems)


def test_lang_has_no_import_cycle():
    edges = _lang_edges()
    done: set[str] = set()

    def visit(module: str, stack: list[str]) -> None:
        if module in stack:
            raise AssertionError("import cycle: " + " -> ".join(stack[stack.index(module):] + [module]))
        if module in done:
            return
        for target in sorted(edges.get(module, ())):
            visit(target, stack + [module])
        done.add(module)

    for module in sorted(edges):
        visit(module, [])


def test_lang_imports_its_own_modules_at_the_top():
    """No function-local imports of reflexdsl modules inside lang: they hid the cycle this layout removed."""
    bad = [f"{path.relative_to(REPO)}:{line}: {target}" for module, (path, imports) in GRAPH.items()
           if module.startswith("reflexdsl.lang") and _longest(LANG_LAYERS, module) != "bench"
           for target, line, local in imports if local and target.startswith("reflexdsl")]
    assert bad == [], "\n".join(bad)


@pytest.mark.parametrize("folder", ["reflexdsl", "envs", "agents", "tests", "examples", "tools"])
def test_nothing_imports_envs_or_agents_by_folder_name(folder):
    bad = []
    for path in sorted((REPO / folder).rglob("*.py")):
        for target, line, _local in _imports(path):
            if target.split(".")[0] in ("envs", "agents"):
                bad.append(f"{path.relative_to(REPO)}:{line}: {target}")
    assert bad == [], "use reflexdsl.envs / reflexdsl.agents:\n" + "\n".join(bad)
