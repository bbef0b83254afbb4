"""The house of ``docs/design.md``: imports point down the layers, close no cycle, and take no
private name of another module (nor do the tests and benchmarks).

Every ``import`` and ``from ... import`` statement of the package is read with :mod:`ast`,
wherever it stands (module level, inside functions, under ``if TYPE_CHECKING``). Dynamic
imports (``importlib.import_module``) of the lazy public namespaces are not statements and are
not seen; the package roots that use them import nothing statically (checked below).
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "uqcat"

# Layers from the bottom up (docs/design.md, "The layers"): module prefix -> layer.
# The longest matching prefix wins.
LAYER_OF_PREFIX = {
    "uqcat": "root",
    "uqcat.worker_cache": "root",
    "uqcat.catenary": "kernel",
    "uqcat.dynamics": "dynamics",
    "uqcat.model": "model",
    "uqcat.uq": "uq",
    "uqcat.study": "study",
    "uqcat.report": "report",
    "uqcat.cli": "cli",
}

# What each layer may import besides itself. The uq layer knows no catenary: it sits above the
# black-box model in the drawing but imports nothing of the kernel, the dynamics or the model.
# The report renders a summary and a run's data that it is given; the study layer, which
# writes a study's outputs, calls it.
MAY_IMPORT = {
    "root": set(),
    "kernel": {"root"},
    "dynamics": {"root", "kernel"},
    "model": {"root", "kernel", "dynamics"},
    "uq": {"root"},
    "report": {"root", "kernel", "dynamics", "model", "uq"},
    "study": {"root", "kernel", "dynamics", "model", "uq", "report"},
    "cli": {"root", "kernel", "dynamics", "model", "uq", "report", "study"},
}

# Imports that break the rules today and are being moved out of the way, one commit at a
# time (docs/design.md, "Where things are moving"). The test fails on any violation not listed
# here and on any entry that no longer occurs, so the list can only shrink.
KNOWN: set[tuple[str, str, str]] = set()


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


MODULES = {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}
# code that uses the package from outside: it may take public names only
USERS = sorted([*(ROOT / "tests").rglob("*.py"), *(ROOT / "benchmarks").rglob("*.py")])


def is_package(name: str) -> bool:
    return MODULES[name].name == "__init__.py"


def layer_of(name: str) -> str:
    best = max((p for p in LAYER_OF_PREFIX if name == p or name.startswith(p + ".")), key=len)
    return LAYER_OF_PREFIX[best]


def is_private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def resolve(importer: str, module: str | None, level: int) -> str:
    if level == 0:
        return module or ""
    base = importer.split(".")
    if not is_package(importer):
        base = base[:-1]
    if level > 1:
        base = base[: len(base) - (level - 1)]
    return ".".join(base + ([module] if module else []))


def imports_of(name: str) -> list[tuple[str, str | None, int]]:
    """(target module, imported name or None, line) for every import of uqcat code."""
    tree = ast.parse(MODULES[name].read_text(), filename=str(MODULES[name]))
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name == "uqcat" or alias.name.startswith("uqcat."):
                    found.append((alias.name, None, node.lineno))
        elif isinstance(node, ast.ImportFrom):
            target = resolve(name, node.module, node.level)
            if not (target == "uqcat" or target.startswith("uqcat.")):
                continue
            for alias in node.names:
                sub = f"{target}.{alias.name}"
                if sub in MODULES:  # ``from pkg import module``
                    found.append((sub, None, node.lineno))
                else:
                    found.append((target, alias.name, node.lineno))
    return found


def defined_names(name: str) -> set[str] | None:
    """Names a module defines at its top level (None when it makes them up on access)."""
    tree = ast.parse(MODULES[name].read_text())
    names: set[str] = set()
    lazy = False
    for node in tree.body:
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            names.add(node.name)
            lazy |= node.name == "__getattr__"
        elif isinstance(node, ast.Assign | ast.AnnAssign):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            for t in targets:
                for n in ast.walk(t):
                    if isinstance(n, ast.Name):
                        names.add(n.id)
                        if n.id in ("_EXPORTS", "_SUBMODULES") and isinstance(node.value,
                                                                            ast.Dict):
                            names |= {k.value for k in node.value.keys
                                      if isinstance(k, ast.Constant)}
        elif isinstance(node, ast.Import | ast.ImportFrom):
            names |= {(a.asname or a.name).split(".")[0] for a in node.names}
        elif isinstance(node, ast.If | ast.Try):
            for sub in ast.walk(node):
                if isinstance(sub, ast.Import | ast.ImportFrom):
                    names |= {(a.asname or a.name).split(".")[0] for a in sub.names}
                elif isinstance(sub, ast.FunctionDef | ast.ClassDef):
                    names.add(sub.name)
                elif isinstance(sub, ast.Assign):
                    names |= {n.id for t in sub.targets for n in ast.walk(t)
                              if isinstance(n, ast.Name)}
    if lazy and not names & {"_EXPORTS", "_SUBMODULES"}:
        return None
    return names | {"__version__"} if name == "uqcat" else names


def private_module(target: str, importer: str) -> bool:
    """A ``_module`` is private to its package: only its siblings may import it."""
    parts = target.split(".")
    for i, part in enumerate(parts):
        if is_private(part):
            package = ".".join(parts[:i])
            return not (importer == package or importer.startswith(package + "."))
    return False


def violations() -> dict[tuple[str, str, str], str]:
    out: dict[tuple[str, str, str], str] = {}
    graph: dict[str, set[str]] = {name: set() for name in MODULES}
    for importer in MODULES:
        for target, imported, line in imports_of(importer):
            where = f"{MODULES[importer].relative_to(ROOT)}:{line}"
            if target not in MODULES:
                out[(importer, target, "missing")] = f"{where}: {target} is not a module"
                continue
            graph[importer].add(target)
            if imported is not None and imported != "*":
                known = defined_names(target)
                if known is not None and imported not in known:
                    out[(importer, f"{target}.{imported}", "missing")] = (
                        f"{where}: {target} has no name {imported}")
            lower, upper = layer_of(importer), layer_of(target)
            if upper != lower and upper not in MAY_IMPORT[lower]:
                out[(importer, target, "layer")] = (
                    f"{where}: {importer} ({lower}) imports {target} ({upper})")
            if imported is not None and is_private(imported) and target != importer:
                out[(importer, f"{target}.{imported}", "private")] = (
                    f"{where}: {importer} imports the private name {target}.{imported}")
            if private_module(target, importer):
                out[(importer, target, "private")] = (
                    f"{where}: {importer} imports the private module {target}")
    for path in USERS:
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.level == 0 and (
                    (node.module or "").startswith("uqcat")):
                for alias in node.names:
                    target = f"{node.module}.{alias.name}"
                    if is_private(alias.name) or private_module(target, "tests"):
                        user = str(path.relative_to(ROOT))
                        out[(user, target, "private")] = (
                            f"{user}:{node.lineno} imports the private name {target}")
    for cycle in cycles(graph):
        out[(cycle[0], cycle[-1], "cycle")] = "import cycle: " + " -> ".join([*cycle, cycle[0]])
    return out


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1 or v in graph[v]:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_every_module_has_a_layer():
    for name in MODULES:
        assert layer_of(name) in MAY_IMPORT, name


def test_imports_follow_the_layers():
    found = violations()
    new = {key: text for key, text in found.items() if key not in KNOWN}
    assert not new, "\n".join(sorted(new.values()))


def test_known_violations_are_still_there():
    """An entry of KNOWN that no longer occurs must leave the list."""
    gone = KNOWN - set(violations())
    assert not gone, sorted(gone)


def test_lazy_namespaces_import_nothing_at_module_level():
    """Package roots that load their names on first use hold no import of uqcat code."""
    for name in ("uqcat", "uqcat.model", "uqcat.uq"):
        tree = ast.parse(MODULES[name].read_text())
        for node in tree.body:
            if isinstance(node, ast.ImportFrom):
                assert not (node.module or "").startswith("uqcat") and node.level == 0, name


def test_the_checker_sees_what_it_should():
    """The walker finds imports inside functions, relative imports and private names."""
    src = "def f():\n    from ..uq.sampling import _hidden\n    from . import figures\n"
    tree = ast.parse(src)
    inner = [n for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)]
    assert resolve("uqcat.report", inner[0].module, inner[0].level) == "uqcat.uq.sampling"
    assert resolve("uqcat.report", inner[1].module, inner[1].level) == "uqcat.report"
    assert resolve("uqcat.study.summary", "definition", 1) == "uqcat.study.definition"
    assert is_private("_hidden") and not is_private("__version__")
    assert private_module("uqcat.uq._results", "uqcat.study.summary")
    assert not private_module("uqcat.uq._results", "uqcat.uq.sobol")
    assert cycles({"a": {"b"}, "b": {"a"}, "c": {"a"}}) == [["a", "b"]]
    # a name that a module does not define is caught (a stale import after a move)
    assert "OUTPUTS" not in defined_names("uqcat.model")
    assert {"OUTPUTS", "error_space"} <= defined_names("uqcat.model.error_space")
    assert {"simulate", "__version__"} <= defined_names("uqcat")


def drawn_files() -> set[str]:
    """The files of the tree in docs/design.md, "The file for each responsibility"."""
    text = (ROOT / "docs" / "design.md").read_text()
    block = text.split("## The file for each responsibility", 1)[1].split("```")[1]
    files, stack = set(), []  # stack of (indent, directory)
    for line in block.splitlines():
        if not line.strip():
            continue
        indent = len(line) - len(line.lstrip())
        first = line.split()[0]
        if first.endswith("/"):
            while stack and stack[-1][0] >= indent:
                stack.pop()
            stack.append((indent, first.rstrip("/")))
            continue
        names = [w for w in line.split() if w.endswith(".py")]
        if not names or not line.lstrip().startswith(names[0]):
            continue  # a description that goes on from the line above
        while stack and stack[-1][0] >= indent:
            stack.pop()
        for name in names:
            files.add("/".join([d for _, d in stack] + [name]))
    return files


def test_design_draws_every_file_where_it_sits():
    drawn = drawn_files()
    # a sub-package's __init__ goes with its directory unless the drawing names it
    actual = {str(p.relative_to(ROOT)) for p in PACKAGE.rglob("*.py")}
    actual = {f for f in actual
              if not f.endswith("/__init__.py") or f == "uqcat/__init__.py" or f in drawn}
    assert not actual - drawn, f"not in docs/design.md: {sorted(actual - drawn)}"
    assert not drawn - actual, f"in docs/design.md but not in the package: {sorted(drawn - actual)}"
