"""The layering the design promises, enforced on the package's import graph.

The import graph is read from the source with :mod:`ast`: every ``import zbvideo...``
and ``from zbvideo... import ...``, at module level *and* inside functions (the lazy
imports the package uses to keep start-up light); imports under ``if TYPE_CHECKING:``
are left out (annotations only, never run).

Modules are grouped into *parts*: each subpackage is one part (``geometry``, ``maps``,
``io``, ``color``, ``batch``, ``cli``), each top-level module is one (``warp``,
``pipeline`` and any ``pipeline_*`` helper module, ``settings`` ...), the package's
``__init__`` is ``root``. The parts sit in these layers, lowest first; a part may import
parts of its own layer or lower ones, never higher ones:

==  =========================================  ===========================================
 0  root, errors, configfile, progress,        independent: the package's lazy names, the
    stages, synth, limits, numbers             exception tree, config-file reading, the
                                               progress bar, the pipeline's queues and
                                               stage clocks, synthetic test scenes, the
                                               up-front size and memory checks, bounded
                                               reading of user numbers
 1  geometry                                   pure maths (never PyAV)
 2  keyframes                                  the λ keyframe file and ``LambdaTrack``
 3  maps                                       every remap grid, ``GridSource`` (never PyAV)
 4  warp                                       the remap kernel, the ``Warper`` protocol
 5  io                                         media files, frames and their warper
 6  color                                      colour management, linear-light warper
 7  settings, presets, analysis                job settings (``Correction``), presets, the
                                               error analysis
 8  jobspec, stills, pipeline, preview, bench  settings → the job objects (for the CLI and
                                               batch), the corrections of stills and video,
                                               the preview, the benchmarks
 9  demo, studio                               the demonstration (runs the pipeline), the
                                               studio (a local page over the preview)
10  batch                                      batch jobs
11  cli                                        the command line
12  __main__                                   ``python -m zbvideo``
==  =========================================  ===========================================

Besides the order: no import cycle among the parts at all (in particular none between
``io`` and ``color``: ``color`` imports ``io``), ``geometry`` and ``maps`` never import
PyAV (``av``), not even for annotations, and only ``cli`` and ``__main__`` import ``cli``.
A new top-level module must be given a layer below (the test says so).

The last two tests check the layering at run time: pure geometry imports without PyAV
and OpenCV, and building the CLI parser loads no media library.
"""

from __future__ import annotations

import ast
import itertools
import pkgutil
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import zbvideo.geometry

PACKAGE = Path(zbvideo.geometry.__file__).resolve().parent.parent

#: Parts by layer, lowest first (see the module docstring).
LAYERS: tuple[tuple[str, ...], ...] = (
    ("root", "errors", "configfile", "progress", "stages", "synth", "limits", "numbers"),
    ("geometry",),
    ("keyframes", "lensdb"),
    ("maps",),
    ("warp",),
    ("io",),
    ("color",),
    ("settings", "presets", "analysis"),
    ("jobspec", "stills", "pipeline", "preview", "bench", "plan"),
    ("demo", "studio"),
    ("batch",),
    ("cli",),
    ("__main__",),
)
LAYER_OF = {part: i for i, parts in enumerate(LAYERS) for part in parts}

#: Parts that must not import PyAV, not even under TYPE_CHECKING.
NO_AV = ("geometry", "maps")


@dataclass(frozen=True)
class Edge:
    """One import statement: ``source`` imports ``target`` at ``path:line``."""

    source: str
    target: str
    path: str
    line: int
    type_checking: bool

    def __str__(self) -> str:
        return f"{self.path}:{self.line}: {self.source} imports {self.target}"


def module_name(path: Path) -> str:
    """``zbvideo.io.frames`` for ``zbvideo/io/frames.py`` (``zbvideo.io`` for its
    ``__init__``)."""
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def part_of(module: str) -> str:
    """The part a module belongs to (its subpackage, or its own name at the top level)."""
    names = module.split(".")
    if len(names) == 1:
        return "root"
    top = names[1]
    if top.startswith("pipeline_"):
        return "pipeline"
    return top


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def imports_of(path: Path, modules: set[str]) -> Iterator[Edge]:
    """Every import statement of one file that names a package module or ``av``.

    Imports inside functions count; ``from zbvideo.x import y`` names ``zbvideo.x.y``
    when that is a module, else ``zbvideo.x``.
    """
    source = module_name(path)
    rel = str(path.relative_to(PACKAGE.parent))
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=rel)

    def resolve(name: str) -> str | None:
        if name == "av" or name.startswith("av."):
            return "av"
        if name != "zbvideo" and not name.startswith("zbvideo."):
            return None
        while name not in modules and "." in name:
            name = name.rsplit(".", 1)[0]
        return name

    def walk(node: ast.AST, tc: bool) -> Iterator[Edge]:
        if isinstance(node, ast.If) and _is_type_checking(node.test):
            for child in node.body:
                yield from walk(child, True)
            for child in node.orelse:
                yield from walk(child, tc)
            return
        targets: list[str | None] = []
        if isinstance(node, ast.Import):
            targets = [resolve(a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            subs = [f"{node.module}.{a.name}" for a in node.names]
            found = [s for s in subs if s in modules]
            targets = found if found else [resolve(node.module)]
            if found and len(found) < len(subs):
                targets.append(resolve(node.module))
        for t in targets:
            if t is not None and t != source:
                yield Edge(source, t, rel, node.lineno, tc)  # type: ignore[attr-defined]
        for child in ast.iter_child_nodes(node):
            yield from walk(child, tc)

    yield from walk(tree, False)


def import_graph() -> list[Edge]:
    """Every import edge of the package (TYPE_CHECKING ones flagged)."""
    files = sorted(PACKAGE.rglob("*.py"))
    modules = {module_name(p) for p in files}
    return [e for p in files for e in imports_of(p, modules)]


def part_cycles(edges: list[Edge]) -> list[list[str]]:
    """One cycle (a list of parts, first = last) per strongly connected group of parts."""
    graph: dict[str, set[str]] = {}
    for e in edges:
        a, b = part_of(e.source), part_of(e.target)
        if a != b:
            graph.setdefault(a, set()).add(b)
            graph.setdefault(b, set())
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    groups: list[set[str]] = []

    def connect(v: str) -> None:  # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                connect(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = set()
            while True:
                w = stack.pop()
                on.discard(w)
                group.add(w)
                if w == v:
                    break
            if len(group) > 1:
                groups.append(group)

    for v in sorted(graph):
        if v not in index:
            connect(v)
    cycles = []
    for group in groups:  # a shortest way back to the start, inside the group
        start = min(group)
        paths = {start: [start]}
        frontier = [start]
        cycle = None
        while frontier and cycle is None:
            nxt = []
            for v in frontier:
                for w in sorted(graph[v] & group):
                    if w == start:
                        cycle = [*paths[v], start]
                        break
                    if w not in paths:
                        paths[w] = [*paths[v], w]
                        nxt.append(w)
                if cycle:
                    break
            frontier = nxt
        assert cycle is not None
        cycles.append(cycle)
    return cycles


def _edges_between(edges: list[Edge], a: str, b: str) -> list[Edge]:
    return [e for e in edges if part_of(e.source) == a and part_of(e.target) == b]


def test_every_part_has_a_layer() -> None:
    edges = import_graph()
    parts = {part_of(module_name(p)) for p in PACKAGE.rglob("*.py")}
    missing = sorted(parts - set(LAYER_OF))
    assert not missing, (f"parts without a layer: {missing}; add each to LAYERS in "
                         "tests/test_architecture.py (and its docstring)")
    assert edges  # the graph is read at all


def test_no_import_cycle_among_the_parts() -> None:
    edges = [e for e in import_graph() if not e.type_checking and e.target != "av"]
    cycles = part_cycles(edges)
    lines = []
    for cycle in cycles:
        lines.append("import cycle: " + " -> ".join(cycle))
        for a, b in itertools.pairwise(cycle):
            lines += [f"    {e}" for e in _edges_between(edges, a, b)[:3]]
    assert not cycles, "\n" + "\n".join(lines)


def test_no_part_imports_a_higher_layer() -> None:
    edges = [e for e in import_graph() if not e.type_checking and e.target != "av"]
    bad = []
    for e in edges:
        a, b = part_of(e.source), part_of(e.target)
        if a in LAYER_OF and b in LAYER_OF and LAYER_OF[a] < LAYER_OF[b]:
            bad.append(f"{e}  ({a}, layer {LAYER_OF[a]}, imports {b}, layer {LAYER_OF[b]})")
    assert not bad, "imports of a higher layer:\n" + "\n".join(bad)


def test_geometry_and_maps_never_import_pyav() -> None:
    bad = [str(e) for e in import_graph() if e.target == "av" and part_of(e.source) in NO_AV]
    assert not bad, "PyAV imported by pure geometry or the grids:\n" + "\n".join(bad)


def test_only_the_command_line_imports_the_command_line() -> None:
    bad = [str(e) for e in import_graph() if part_of(e.target) == "cli"
           and part_of(e.source) not in ("cli", "__main__")]
    assert not bad, "the library imports the CLI:\n" + "\n".join(bad)


def test_the_graph_sees_lazy_imports_and_skips_type_checking_ones() -> None:
    # The reader itself: an import inside a function is an edge, one under
    # `if TYPE_CHECKING:` is flagged (warp.py imports maps.base for annotations only).
    edges = import_graph()
    assert any(e.source == "zbvideo.pipeline" and e.target == "zbvideo.color.resample"
               and not e.type_checking for e in edges)  # lazy, inside _make_warper
    assert any(e.source == "zbvideo.warp" and e.target == "zbvideo.maps.base"
               and e.type_checking for e in edges)
    assert part_cycles([Edge("zbvideo.geometry.x", "zbvideo.cli.main", "x", 1, False),
                        Edge("zbvideo.cli.main", "zbvideo.geometry", "y", 1, False)]) == [
        ["cli", "geometry", "cli"]]


def test_geometry_imports_without_pyav_or_opencv() -> None:
    # Every geometry module imports in an interpreter where av and cv2 cannot be imported.
    mods = [f"zbvideo.geometry.{m.name}" for m in pkgutil.iter_modules(zbvideo.geometry.__path__)]
    assert "zbvideo.geometry.projection" in mods and "zbvideo.geometry.lens" in mods
    code = (
        "import sys\n"
        "sys.modules['av'] = None\n"  # None in sys.modules makes `import av` raise
        "sys.modules['cv2'] = None\n"
        f"for m in {mods!r}:\n"
        "    __import__(m)\n"
        "bad = sorted(k for k in sys.modules if k.split('.')[0] in ('av', 'cv2')\n"
        "             and sys.modules[k] is not None)\n"
        "assert not bad, bad\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr


def test_building_the_command_line_imports_no_media_library() -> None:
    # The CLI parses and calls the library: building the parser for any command loads
    # neither PyAV nor scipy.optimize (each subcommand imports its library in run()).
    code = (
        "import sys\n"
        "from zbvideo.cli.main import build_parser\n"
        "build_parser()\n"
        "print(' '.join(sorted(k for k in ('av', 'scipy.optimize') if k in sys.modules)))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "", f"imported at parser build: {proc.stdout.strip()}"
