"""Measure the shape of the house and fail on a breach of its rules: ``make house``.

Prints, for the code under ``orchestrator/`` and ``src/`` (less the math kernels of ``src/auvsync_core``):
- each package's modules and lines, the 10 largest modules, the 10 longest functions;
- the import graph of ``auvsync_orchestrator.*``, package by package, with the number of imports on each arrow;
- the breaches of :data:`RULES`: a module over 450 lines, a function over 80, a circle of imports
  between modules, an import from a lower floor up to a higher one (or sideways between two packages
  of one floor that may not see each other), a package whose ``__init__`` does not say what it may
  import, a package missing from ``[tool.setuptools] packages``.

Every ``import`` counts wherever it stands: at module level, inside a function (a lazy import closes
a circle at run time as surely as one at the top), under ``if TYPE_CHECKING:``.  A relative import is
resolved against the importing module's package, and ``from X import y`` points at the submodule
``X.y`` when there is one, else at ``X``.  An arrow ends at the module named, not at its parent
packages (as pydeps and import-linter draw them).  The code of ``src/`` (the FMUs, the math) sits
below every floor: an import of ``auvsync_orchestrator`` from there runs up too.  Imports made by name at
run time (``importlib.import_module``) are not seen.

``python tests/house.py [--json] [--root DIR]``: exit 0 with no breach, 1 with one or more.
Standard library only.  :func:`measure` returns the :class:`Report` the tests inspect.
"""

from __future__ import annotations

import argparse
import ast
import fnmatch
import json
import sys
import tomllib
from collections import Counter, defaultdict
from dataclasses import asdict, dataclass, field
from pathlib import Path

# The rules, as data (house.md of issue 17).  A module belongs to the floor of the longest package
# name that is a prefix of its own; it may import its own package, and packages on lower floors.
# Packages on one floor may import each other only where the floor says so.
RULES = {
    # the measured folders and the import name of each: pyproject.toml's [tool.setuptools] package-dir (roots())
    # not measured for sizes: the math kernels may follow the paper's equations in order
    "skip": ("src/auvsync_core", "*.egg-info"),
    "max_module_lines": 450,
    "max_function_lines": 80,
    # the import graph, its floors and the docstrings are those of this package
    "graph": "auvsync_orchestrator",
    # (rank, packages, may the packages of this floor import each other)
    "floors": (
        (0, ("auvsync_orchestrator", "auvsync_orchestrator.common"), True),
        (1, ("auvsync_orchestrator.scenario",), False),
        (2, ("auvsync_orchestrator.fmus",), False),
        (3, ("auvsync_orchestrator.results",), False),
        (4, ("auvsync_orchestrator.cosim", "auvsync_orchestrator.reference"), False),
        (5, ("auvsync_orchestrator.run", "auvsync_orchestrator.results.figures"), False),
        (6, tuple(f"auvsync_orchestrator.{p}" for p in ("campaign", "cli", "__main__", "commands", "api", "docgen", "commands_tools", "report")), True),
        # the top-level package of ``import auvsync`` (src/auvsync): it re-exports auvsync_orchestrator.api, above every floor
        (7, ("auvsync",), False),
    ),
    # every package's __init__ opens with a docstring that holds this
    "docstring_marker": "May import:",
    "pyproject": "pyproject.toml",
    "top": 10,
}


@dataclass
class Module:
    path: str  # relative to the root, with /
    name: str  # dotted import name
    package: str  # the package it belongs to (itself for an __init__)
    lines: int


@dataclass
class Function:
    path: str
    name: str  # Class.method, outer.inner
    start: int  # first line, its decorators included
    end: int
    lines: int


@dataclass
class Import:
    source: str  # importing module
    target: str  # imported module
    path: str
    line: int
    where: str  # "module", "function f", "TYPE_CHECKING", ...


@dataclass
class Breach:
    kind: str  # module-size, function-size, circle, upward, docstring, package, pyproject, syntax, unresolved
    where: str
    message: str


@dataclass
class Report:
    root: str
    modules: list[Module] = field(default_factory=list)
    functions: list[Function] = field(default_factory=list)
    imports: list[Import] = field(default_factory=list)
    circles: list[dict] = field(default_factory=list)  # {"modules": [...], "edges": [...], "cycle": [...]}
    breaches: list[Breach] = field(default_factory=list)

    def kinds(self) -> Counter:
        return Counter(b.kind for b in self.breaches)

    def package_graph(self) -> dict[tuple[str, str], int]:
        """Imports between the packages of the floors: (importer, imported) -> number of import statements."""
        floors = floor_table()
        edges: Counter = Counter()
        for imp in self.imports:
            a, b = floor_of(imp.source, floors)[1], floor_of(imp.target, floors)[1]
            if a != b:
                edges[a, b] += 1
        return dict(sorted(edges.items()))

    def to_json(self) -> dict:
        top = RULES["top"]
        packages = defaultdict(lambda: {"modules": {}, "lines": 0})
        for m in self.modules:
            packages[m.package]["modules"][m.name] = m.lines
            packages[m.package]["lines"] += m.lines
        return {
            "root": self.root,
            "rules": {k: v for k, v in RULES.items() if k != "top"},
            "packages": dict(sorted(packages.items())),
            "largest_modules": [asdict(m) for m in largest_modules(self, top)],
            "longest_functions": [asdict(f) for f in longest_functions(self, top)],
            "package_imports": [{"from": a, "to": b, "imports": n} for (a, b), n in self.package_graph().items()],
            "imports": [asdict(i) for i in self.imports],
            "circles": self.circles,
            "breaches": [asdict(b) for b in self.breaches],
            "breach_counts": dict(sorted(self.kinds().items())),
        }


def floor_table() -> dict[str, tuple[int, bool]]:
    return {pkg: (rank, peers) for rank, pkgs, peers in RULES["floors"] for pkg in pkgs}


def floor_of(module: str, floors: dict[str, tuple[int, bool]]) -> tuple[int, str, bool]:
    """(rank, package of the floor table, peers allowed) by the longest package-prefix match.

    A module outside the graph's package (``src/``: the FMUs' code and the math) is below every floor: rank -1.
    """
    best = max((p for p in floors if module == p or module.startswith(p + ".")), key=len, default=None)
    if best is None:
        return -1, module.partition(".")[0], False
    rank, peers = floors[best]
    return rank, best, peers


def largest_modules(report: Report, n: int) -> list[Module]:
    return sorted(report.modules, key=lambda m: (-m.lines, m.path))[:n]


def longest_functions(report: Report, n: int) -> list[Function]:
    return sorted(report.functions, key=lambda f: (-f.lines, f.path, f.start))[:n]


# ----------------------------------------------------------------------------- reading the tree


def _skipped(rel: str) -> bool:
    """Is this file (path relative to the root) under a folder of RULES["skip"] (a path, or a pattern for one folder's name)?"""
    parts = rel.split("/")
    return any(rel.startswith(pat + "/") if "/" in pat else any(fnmatch.fnmatch(part, pat) for part in parts[:-1]) for pat in RULES["skip"])


def _module_name(rel_parts: tuple[str, ...], prefix: str) -> tuple[str, str]:
    """(module, package) of a file, from its path parts below its root."""
    parts = list(rel_parts)
    is_init = parts[-1] == "__init__.py"
    parts[-1] = parts[-1][:-3]
    if is_init:
        parts.pop()
    dotted = ".".join(p for p in [prefix, *parts] if p)
    package = dotted if is_init else dotted.rpartition(".")[0]
    return dotted, package


def _setuptools(root: Path) -> dict:
    """pyproject.toml's [tool.setuptools] table (OSError or tomllib.TOMLDecodeError when the file cannot be read)."""
    return tomllib.loads((root / RULES["pyproject"]).read_text(encoding="utf-8")).get("tool", {}).get("setuptools", {})


def roots(root: Path) -> dict[str, str]:
    """The measured folders (relative to root) and the import name of each: setuptools' package-dir of pyproject.toml."""
    try:
        setuptools = _setuptools(root)
    except (OSError, tomllib.TOMLDecodeError):
        setuptools = {}
    package_dir = setuptools.get("package-dir") or {"": "src"}
    return {folder.rstrip("/"): name for name, folder in package_dir.items()}


def graph_folder(root: Path) -> str:
    """The folder of the graph's package (``orchestrator``)."""
    return next((folder for folder, name in roots(root).items() if name == RULES["graph"]), RULES["graph"])


def _walk(root: Path, pattern: str):
    """(base, file, prefix) of every file matching pattern under the measured roots, each under its most specific root."""
    found = roots(root)
    for folder, prefix in found.items():
        base = root / folder
        if not base.is_dir():
            continue
        inner = [root / other for other in found if other != folder and (root / other).is_relative_to(base)]
        for file in sorted(base.rglob(pattern)):
            if "__pycache__" in file.parts or any(file.is_relative_to(i) for i in inner):
                continue
            yield base, file, prefix


def python_files(root: Path) -> list[tuple[Path, str, str, str]]:
    """(file, path relative to root, module, package) of every .py under the measured roots."""
    found = []
    for base, file, prefix in _walk(root, "*.py"):
        name, package = _module_name(file.relative_to(base).parts, prefix)
        found.append((file, file.relative_to(root).as_posix(), name, package))
    return found


class _Walker(ast.NodeVisitor):
    """Functions with their spans, and imports with where they stand."""

    def __init__(self):
        self.scope: list[str] = []
        self.context: list[str] = []
        self.functions: list[tuple[str, int, int]] = []
        self.imports: list[tuple[ast.Import | ast.ImportFrom, str]] = []

    def _def(self, node):
        start = min([node.lineno, *(d.lineno for d in node.decorator_list)])
        name = ".".join([*self.scope, node.name])
        self.functions.append((name, start, node.end_lineno))
        self.scope.append(node.name)
        self.context.append(f"function {name}")
        self.generic_visit(node)
        self.context.pop()
        self.scope.pop()

    visit_FunctionDef = visit_AsyncFunctionDef = _def

    def visit_ClassDef(self, node):
        self.scope.append(node.name)
        self.generic_visit(node)
        self.scope.pop()

    def visit_If(self, node):
        test = node.test
        if (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"):
            self.visit(test)
            self.context.append("TYPE_CHECKING")
            for stmt in node.body:
                self.visit(stmt)
            self.context.pop()
            for stmt in node.orelse:
                self.visit(stmt)
        else:
            self.generic_visit(node)

    def _import(self, node):
        self.imports.append((node, self.context[-1] if self.context else "module"))

    visit_Import = visit_ImportFrom = _import


def _resolve(node: ast.Import | ast.ImportFrom, package: str, known: set[str]) -> tuple[list[str], list[str]]:
    """The orchestrator modules an import statement points at, and the names it could not resolve."""
    graph = RULES["graph"]

    def ours(name: str) -> bool:
        return name == graph or name.startswith(graph + ".")

    targets, unresolved = [], []
    if isinstance(node, ast.Import):
        for alias in node.names:
            if ours(alias.name):
                (targets if alias.name in known else unresolved).append(alias.name)
        return targets, unresolved
    if node.level:
        base = package.split(".") if package else []
        if node.level - 1 >= len(base):  # beyond the top-level package
            return [], ["." * node.level + (node.module or "")]
        base = base[: len(base) - (node.level - 1)]
        module = ".".join([*base, *(node.module.split(".") if node.module else [])])
    else:
        module = node.module or ""
    if not ours(module):
        return [], []
    if module not in known:
        return [], [module]
    for alias in node.names:
        sub = f"{module}.{alias.name}"
        targets.append(sub if alias.name != "*" and sub in known else module)
    return list(dict.fromkeys(targets)), unresolved


# ----------------------------------------------------------------------------- the checks


def _check_sizes(report: Report) -> None:
    for m in report.modules:
        if m.lines > RULES["max_module_lines"]:
            report.breaches.append(Breach("module-size", m.path, f"{m.name}: {m.lines} lines (limit {RULES['max_module_lines']})"))
    for f in report.functions:
        if f.lines > RULES["max_function_lines"]:
            report.breaches.append(Breach("function-size", f"{f.path}:{f.start}", f"{f.name}: {f.lines} lines (limit {RULES['max_function_lines']})"))


def _strongly_connected(nodes: list[str], edges: dict[str, set[str]]) -> list[list[str]]:
    """Tarjan's algorithm, iteratively; components of more than one module."""
    index, low, on_stack, stack, components, counter = {}, {}, set(), [], [], [0]
    for start in nodes:
        if start in index:
            continue
        work = [(start, iter(sorted(edges.get(start, ()))))]
        index[start] = low[start] = counter[0]
        counter[0] += 1
        stack.append(start)
        on_stack.add(start)
        while work:
            node, children = work[-1]
            for child in children:
                if child not in index:
                    index[child] = low[child] = counter[0]
                    counter[0] += 1
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(edges.get(child, ())))))
                    break
                if child in on_stack:
                    low[node] = min(low[node], index[child])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[node])
                if low[node] == index[node]:
                    component = []
                    while True:
                        top = stack.pop()
                        on_stack.discard(top)
                        component.append(top)
                        if top == node:
                            break
                    if len(component) > 1:
                        components.append(sorted(component))
    return sorted(components)


def _a_cycle(component: list[str], edges: dict[str, set[str]]) -> list[str]:
    """One shortest circle through the component's first module (breadth first), closed: [a, b, a]."""
    members, start = set(component), component[0]
    parent, queue = {start: None}, [start]
    while queue:
        node = queue.pop(0)
        for child in sorted(edges.get(node, ())):
            if child == start:
                path = [node]
                while parent[path[-1]] is not None:
                    path.append(parent[path[-1]])
                return [*reversed(path), start]
            if child in members and child not in parent:
                parent[child] = node
                queue.append(child)
    return component  # not reached: a component of two or more always has a circle


def _check_graph(report: Report) -> None:
    edges: dict[str, set[str]] = defaultdict(set)
    for imp in report.imports:
        edges[imp.source].add(imp.target)
    graph_modules = sorted(m.name for m in report.modules if m.name == RULES["graph"] or m.name.startswith(RULES["graph"] + "."))
    for component in _strongly_connected(graph_modules, edges):
        members = set(component)
        closing = [i for i in report.imports if i.source in members and i.target in members]
        cycle = _a_cycle(component, edges)
        report.circles.append({"modules": component, "cycle": cycle, "edges": [asdict(i) for i in closing]})
        lines = "; ".join(f"{i.source} -> {i.target} ({i.path}:{i.line}, {i.where})" for i in closing)
        report.breaches.append(Breach("circle", " <-> ".join(component), f"circle {' -> '.join(cycle)}; its imports: {lines}"))
    floors = floor_table()
    for imp in report.imports:
        (r_src, p_src, peers), (r_dst, p_dst, _) = floor_of(imp.source, floors), floor_of(imp.target, floors)
        if p_src == p_dst or r_dst < r_src or (r_dst == r_src and peers):
            continue
        how = "up" if r_dst > r_src else "sideways"
        report.breaches.append(Breach("upward", f"{imp.path}:{imp.line}",
                                      f"{imp.source} (floor {r_src}, {p_src}) imports {imp.target} (floor {r_dst}, {p_dst}): {how}, {imp.where}"))


def _package_dirs(root: Path) -> dict[str, Path]:
    """Every folder with an __init__.py under the measured roots, by its import name."""
    found = {}
    for base, init, prefix in _walk(root, "__init__.py"):
        found[".".join(p for p in [prefix, *init.parent.relative_to(base).parts] if p)] = init.parent
    return found


def _check_packages(root: Path, report: Report, trees: dict[str, ast.Module]) -> None:
    graph, marker = RULES["graph"], RULES["docstring_marker"]
    dirs = _package_dirs(root)
    for name, folder in dirs.items():
        if name != graph and not name.startswith(graph + "."):
            continue
        tree = trees.get(name)
        doc = ast.get_docstring(tree) if tree is not None else None
        rel = (folder / "__init__.py").relative_to(root).as_posix()
        if tree is not None and (doc is None or marker not in doc):
            report.breaches.append(Breach("docstring", rel, f"package {name}: its __init__ does not open with a docstring saying {marker!r}"))
    base = root / graph_folder(root)
    if base.is_dir():
        for folder in sorted(p for p in base.rglob("*") if p.is_dir() and "__pycache__" not in p.parts):
            if any(folder.glob("*.py")) and not (folder / "__init__.py").exists():
                report.breaches.append(Breach("package", folder.relative_to(root).as_posix(), "a folder of modules without __init__.py (not a package)"))
    try:
        setuptools = _setuptools(root)
    except (OSError, tomllib.TOMLDecodeError) as exc:
        report.breaches.append(Breach("pyproject", RULES["pyproject"], f"cannot read it: {exc}"))
        return
    listed = setuptools.get("packages")
    if not isinstance(listed, list):
        report.breaches.append(Breach("pyproject", RULES["pyproject"], "[tool.setuptools] has no list of packages"))
        return
    for name in dirs:
        if name not in listed:
            folder = dirs[name].relative_to(root).as_posix()
            report.breaches.append(Breach("pyproject", RULES["pyproject"], f"package {name} ({folder}) is not in [tool.setuptools] packages"))
    package_dir = setuptools.get("package-dir", {})
    for name in listed:
        key = max((k for k in package_dir if k == "" or name == k or name.startswith(k + ".")), key=len, default="")
        rest = name[len(key):].lstrip(".").split(".") if name != key else []
        folder = root.joinpath(package_dir.get(key, ""), *[p for p in rest if p])
        data_only = folder.is_dir() and not any(folder.glob("*.py"))  # a folder of package data (the C sources): no __init__
        if not (folder / "__init__.py").is_file() and not data_only:
            init = (folder / "__init__.py").relative_to(root).as_posix()
            report.breaches.append(Breach("pyproject", RULES["pyproject"], f"[tool.setuptools] packages lists {name}, but {init} does not exist"))


def measure(root: Path) -> Report:
    """Measure the tree at root against :data:`RULES`."""
    root = Path(root)
    report = Report(root=str(root))
    files = python_files(root)
    known = {name for _, _, name, _ in files}
    trees: dict[str, ast.Module] = {}
    for file, rel, name, package in files:
        text = file.read_text(encoding="utf-8")
        try:
            tree = ast.parse(text, filename=rel)
        except SyntaxError as exc:
            report.breaches.append(Breach("syntax", f"{rel}:{exc.lineno}", f"cannot parse: {exc.msg}"))
            continue
        trees[name] = tree
        walker = _Walker()
        walker.visit(tree)
        if not _skipped(rel):
            report.modules.append(Module(rel, name, package, len(text.splitlines())))
            report.functions.extend(Function(rel, f, a, b, b - a + 1) for f, a, b in walker.functions)
        for node, where in walker.imports:
            targets, unresolved = _resolve(node, package, known)
            report.imports.extend(Import(name, t, rel, node.lineno, where) for t in targets if t != name)
            report.breaches.extend(Breach("unresolved", f"{rel}:{node.lineno}", f"{name} imports {u}, which is no module here ({where})") for u in unresolved)
    _check_sizes(report)
    _check_graph(report)
    _check_packages(root, report, trees)
    return report


# ----------------------------------------------------------------------------- the printed report


def render(report: Report) -> str:
    out, top = [], RULES["top"]
    by_package = defaultdict(list)
    for m in report.modules:
        by_package[m.package].append(m)
    out.append(f"House of {report.root}: {len(report.modules)} modules, {sum(m.lines for m in report.modules)} lines "
               f"(not measured: {', '.join(RULES['skip'])})\n")
    out.append("Packages (lines):")
    for package in sorted(by_package):
        mods = sorted(by_package[package], key=lambda m: m.name)
        out.append(f"  {package or '(top level)'}: {sum(m.lines for m in mods)} lines in {len(mods)} modules")
        out.extend(f"      {m.lines:5d}  {m.path}" for m in mods)
    out.append(f"\n{top} largest modules (limit {RULES['max_module_lines']}):")
    out.extend(f"  {m.lines:5d}  {m.path}" for m in largest_modules(report, top))
    out.append(f"\n{top} longest functions (limit {RULES['max_function_lines']}):")
    out.extend(f"  {f.lines:5d}  {f.path}:{f.start}  {f.name}" for f in longest_functions(report, top))
    floors = floor_table()
    out.append("\nImports between packages (floor: package -> floor: package, import statements):")
    for (a, b), n in report.package_graph().items():
        out.append(f"  {floor_of(a, floors)[0]}: {a} -> {floor_of(b, floors)[0]}: {b}  ({n})")
    counts = report.kinds()
    if not report.breaches:
        out.append("\nNo breach.")
    else:
        out.append(f"\n{len(report.breaches)} breach{'es' if len(report.breaches) > 1 else ''}: " + ", ".join(f"{n} {k}" for k, n in sorted(counts.items())))
        for b in sorted(report.breaches, key=lambda b: (b.kind, b.where)):
            out.append(f"  [{b.kind}] {b.where}: {b.message}")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="tests/house.py", description="module and function sizes, the import graph and its breaches")
    p.add_argument("--root", type=Path, default=Path(__file__).resolve().parent.parent, help="the repository (default: this one)")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    args = p.parse_args(argv)
    if not (args.root / graph_folder(args.root)).is_dir():
        p.error(f"--root {args.root}: no {graph_folder(args.root)}/ folder there")
    report = measure(args.root)
    print(json.dumps(report.to_json(), indent=2) if args.json else render(report))
    return 1 if report.breaches else 0


if __name__ == "__main__":
    sys.exit(main())
