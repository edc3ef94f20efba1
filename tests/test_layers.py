"""The package's architecture: every import goes down the stated layers, no two modules
import each other (directly or through others), :mod:`mldenv.geometry` alone imports the
native core, every part says what it owns, and no module grows long without saying why.

Imports are read from the source with :mod:`ast`, wherever they stand: at the top, inside
functions, under ``TYPE_CHECKING``.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

import mldenv

PACKAGE = Path(mldenv.__file__).parent
README = Path(__file__).resolve().parents[1] / "README.md"

#: Bottom to top: a module may import modules of its own layer or below, never above.
LAYERS: tuple[tuple[str, ...], ...] = (
    ("mldenv._core", "mldenv.geometry", "mldenv.records", "mldenv.policies"),
    ("mldenv.sim",),
    ("mldenv.sensing",),
    ("mldenv.world",),
    ("mldenv.envs",),
    ("mldenv.perception",),
    ("mldenv.learning",),
    ("mldenv.cluster",),
    ("mldenv.bench",),
    ("mldenv.cli", "mldenv.__main__", "mldenv"),
)
#: Lines past which a module's docstring must say why it is long.
LONG = 500


def module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


MODULES = {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}
KNOWN = set(MODULES) | {"mldenv._core"}


def layer(module: str) -> int:
    """The index of the layer whose longest prefix names ``module``."""
    best, depth = None, -1
    for i, names in enumerate(LAYERS):
        for name in names:
            if (module == name or module.startswith(name + ".")) and len(name) > depth:
                best, depth = i, len(name)
    if best is None:
        raise AssertionError(f"{module} is in no layer: add its package to LAYERS")
    return best


def imports(module: str) -> set[str]:
    """The package's modules that ``module`` imports, anywhere in its source."""
    path = MODULES[module]
    tree = ast.parse(path.read_text(), str(path))
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.split(".")[0] == "mldenv"}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*anchor, base] if base else anchor)
            if base.split(".")[0] != "mldenv":
                continue
            for a in node.names:
                # `from mldenv import geometry` imports the module mldenv.geometry.
                sub = f"{base}.{a.name}"
                out.add(sub if sub in KNOWN else base)
    return out - {module}


GRAPH = {m: imports(m) for m in MODULES}


def test_every_module_is_in_a_layer_and_every_import_is_known() -> None:
    for module, targets in GRAPH.items():
        layer(module)
        unknown = targets - KNOWN
        assert not unknown, f"{module} imports {sorted(unknown)}, which do not exist"


def test_imports_go_down_the_layers() -> None:
    upward = [
        f"{a} (layer {layer(a)}) imports {b} (layer {layer(b)})"
        for a, targets in GRAPH.items()
        for b in sorted(targets)
        if layer(b) > layer(a)
    ]
    assert not upward, "imports that go up the layers:\n" + "\n".join(upward)


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """A cycle of imports as the list of its modules (the first repeated at the end), or
    None; depth-first, so the one found first in module order."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        stack.append(m)
        for t in sorted(graph.get(m, ())):
            if state.get(t) == 1:
                return [*stack[stack.index(t) :], t]
            if t not in state and (cycle := visit(t)) is not None:
                return cycle
        stack.pop()
        state[m] = 2
        return None

    for m in sorted(graph):
        if m not in state and (cycle := visit(m)) is not None:
            return cycle
    return None


def test_no_module_imports_itself_through_others() -> None:
    cycle = find_cycle(GRAPH)
    assert cycle is None, "import cycle: " + " -> ".join(cycle or [])


def test_the_checks_catch_what_they_must() -> None:
    # The cycle finder on hand-made graphs: it must not pass everything.
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": set()}) is None
    assert layer("mldenv.world.workspace") > layer("mldenv.sensing.camera")
    assert layer("mldenv.cli.arms") == len(LAYERS) - 1


def test_geometry_alone_imports_the_native_core() -> None:
    importers = sorted(m for m, t in GRAPH.items() if "mldenv._core" in t)
    # The package's top reads the version string from it, nothing more.
    assert importers[0] == "mldenv"
    outside = [m for m in importers[1:] if not m.startswith("mldenv.geometry.")]
    assert not outside, f"only mldenv.geometry's modules may import the native core: {outside}"


@pytest.mark.parametrize("module", sorted(MODULES))
def test_every_module_says_what_it_is(module: str) -> None:
    path = MODULES[module]
    doc = ast.get_docstring(ast.parse(path.read_text()))
    assert doc, f"{module} has no docstring"
    if path.name == "__init__.py" and module != "mldenv":
        assert re.search(r"Layer \d", doc), f"{module} must say its layer and what it imports"
    lines = len(path.read_text().splitlines())
    if lines > LONG:
        assert "Why this module is long:" in doc, f"{module} has {lines} lines and no reason"


def test_readme_lists_the_layers_in_this_order() -> None:
    text = README.read_text()
    section = text[text.index("## Layout") :]
    section = section[: section.index("\n## ", 1)]
    folders = re.findall(r"^- `python/mldenv/(\w+)/?`", section, re.M)
    packages = [f"mldenv.{f}" for f in folders]
    order = [layer(p) for p in packages]
    assert order == sorted(order), f"the README's layout is not in layer order: {folders}"
    parts = {p for names in LAYERS[1:-1] for p in names}
    assert parts <= set(packages), f"the README's layout misses {sorted(parts - set(packages))}"
