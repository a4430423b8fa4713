"""The layout the design promises (docs/design.md): the core's modules depend downward only,
no core file grows past about 500 lines of code, and the Python layer stays thin."""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CORE = ROOT / "rust" / "astw-core" / "src"
#: Folders whose files are modules of their own (`retrieval::select`); elsewhere a file's
#: dependencies count for its top-level module.
FOLDERS = ("retrieval", "io")


def code_lines(path: Path, comment: str) -> int:
    lines = (line.strip() for line in path.read_text().splitlines())
    return sum(1 for line in lines if line and not line.startswith(comment))


def module_of(path: Path) -> str:
    parts = list(path.relative_to(CORE).with_suffix("").parts)
    if parts[-1] == "mod":
        parts.pop()
    if parts[0] not in FOLDERS:
        parts = parts[:1]
    return "::".join(parts[:2])


def reexports() -> dict[str, str]:
    """What lib.rs re-exports at the crate root, by name: `Partitioner` -> `partition`."""
    names: dict[str, str] = {}
    for path, group in re.findall(r"pub use ([\w:]+)::\{([^}]*)\};", (CORE / "lib.rs").read_text()):
        for name in group.split(","):
            names[name.strip()] = path
    for path, name in re.findall(r"pub use ([\w:]+)::(\w+);", (CORE / "lib.rs").read_text()):
        names[name] = path
    return names


def dependencies() -> dict[str, set[str]]:
    """Each core module's imports of other modules of the crate (tests and doc comments aside)."""
    exported = reexports()
    graph: dict[str, set[str]] = {}
    for path in CORE.rglob("*.rs"):
        if path.name in ("lib.rs", "tests.rs", "testing.rs"):
            continue
        module = module_of(path)
        text = path.read_text().split("#[cfg(test)]\nmod tests")[0]
        text = "\n".join(line for line in text.splitlines() if not line.strip().startswith("//"))
        used: set[str] = set()
        for group in re.findall(r"crate::\{([^}]*)\}", text):
            used.update(name.strip() for name in group.split(","))
        used.update(re.findall(r"crate::((?:\w+::)*\w+)", text))
        if module.startswith(FOLDERS):
            folder = module.split("::")[0]
            used.update(f"{folder}::{name}" for name in re.findall(r"use super::(\w+)", text))
        targets = set()
        for name in used:
            name = exported.get(name.split("::")[0], name) if "::" not in name or name in exported else name
            parts = name.split("::")
            target = "::".join(parts[:2]) if parts[0] in FOLDERS and len(parts) > 1 else parts[0]
            targets.add(target)
        graph.setdefault(module, set()).update(targets - {module})
    known = set(graph)
    return {module: {d for d in deps if d in known} for module, deps in graph.items()}


def test_the_core_has_no_import_cycle() -> None:
    graph = dependencies()
    assert {"partition", "frames", "window", "retrieval::select", "retrieval::lease"} <= set(graph)
    # A module's parent folder (io) may re-export its children; the children depend on it.
    parents = {module: module.split("::")[0] for module in graph if "::" in module}
    state: dict[str, str] = {}

    def visit(module: str, path: list[str]) -> None:
        state[module] = "open"
        for dependency in sorted(graph[module]):
            if parents.get(module) == dependency or parents.get(dependency) == module:
                continue
            if state.get(dependency) == "open":
                raise AssertionError(" -> ".join([*path, module, dependency]))
            if dependency not in state:
                visit(dependency, [*path, module])
        state[module] = "done"

    for module in sorted(graph):
        if module not in state:
            visit(module, [])


def test_no_core_file_is_large() -> None:
    sizes = {path.relative_to(CORE).as_posix(): code_lines(path, "//") for path in CORE.rglob("*.rs")}
    assert max(sizes.values()) <= 500, sorted(sizes.items(), key=lambda item: -item[1])[:3]


def test_the_python_layer_is_thin() -> None:
    """The engine's API and the file front door; apart are the jobs and adapters that load
    on use: the CLI, its outputs and worker pools, the dataset job, evaluation, rendering, Tonic, the
    readers through other libraries (h5py, aedat), synthetic scenes and the oracle."""
    package = ROOT / "python" / "astw"
    apart = {
        "cli.py",
        "_outputs.py",
        "_workers.py",
        "_readers.py",
        "_aedat_child.py",
        "filters.py",
        "rvt.py",
        "evaluation.py",
        "render.py",
        "tonic.py",
        "synthetic.py",
        "_reference.py",
    }
    files = [path for path in package.glob("*.py") if path.name not in apart]
    assert sum(logic_lines(path) for path in files) < 800


def logic_lines(path: Path) -> int:
    """Lines of a module, less its ``@overload`` signatures and the blank lines after them
    (types for checkers, no logic)."""
    lines = path.read_text().splitlines()
    typing_only: set[int] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.FunctionDef) and any(
            getattr(d, "id", getattr(d, "attr", "")) == "overload" for d in node.decorator_list
        ):
            end = node.end_lineno or node.lineno
            while end < len(lines) and not lines[end].strip():
                end += 1
            typing_only.update(range(node.decorator_list[0].lineno, end + 1))
    return len(lines) - len(typing_only)
