"""The package's imports run one way (issue 20): core → dataset format → simulation → env → methods →
dataset building → runner → results → command line. Every ``import`` counts, also those inside
functions (a lazy import is still a dependency). A new upward edge or cycle fails here; fix the
design, or — with a reason written beside it — add it to ALLOWED."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
# module prefix → layer (the longest matching prefix wins). A module may import its own layer or lower.
LAYERS: dict[str, int] = {
    # 0 core: no knowledge of datasets, simulation or methods
    "h2g_bench._gl": 0, "h2g_bench.geometry": 0, "h2g_bench.grippers": 0, "h2g_bench.metrics": 0,
    "h2g_bench.plan": 0, "h2g_bench.sdf": 0, "h2g_bench.vcs": 0, "h2g_bench.process_pool": 0,
    "h2g_bench.seeding": 0, "h2g_bench.cache": 0, "h2g_bench.formats": 0, "h2g_bench.grasping": 0,
    "h2g_bench.manipulation": 0, "h2g_bench.numeric_platform": 0, "h2g_bench.batched_map": 0,
    "h2g_bench.raycast": 0, "h2g_bench.surface_voxels": 0,
    "h2g_bench.sim.scene_constants": 0,  # the table's and scene's dimensions: facts, not simulation
    # 1 the dataset format, the method API and what a row means
    "h2g_bench.data": 1, "h2g_bench.registry": 1, "h2g_bench.scoring": 1, "h2g_bench.run_files": 1,
    # 2 simulation
    "h2g_bench.sim": 2,
    # 3 the env
    "h2g_bench.envs": 3,
    # 4 methods and their learned components (they may use kinematics, never the env)
    "h2g_bench.learning": 4, "h2g_bench.methods": 4,
    # 5 building datasets (generator, suites, oracle validation, import, stats) and making the env from a suite
    "h2g_bench.synth": 5, "h2g_bench.make_env": 5,
    # 6 evaluation
    "h2g_bench.runner": 6, "h2g_bench.ray_backend": 6, "h2g_bench.render": 6,
    "h2g_bench.vector_runner": 6,
    # 7 results
    "h2g_bench.leaderboard": 7, "h2g_bench.comparisons": 7, "h2g_bench.seed_spread": 7, "h2g_bench.results_site": 7,
    "h2g_bench.training_seeds": 7,
    "h2g_bench.episode_viewer": 7,
    # 8 the command line
    "h2g_bench.cli": 8,
}
# Edges that the layer order allows but the design forbids.
FORBIDDEN = [("h2g_bench.methods", "h2g_bench.envs"), ("h2g_bench.learning", "h2g_bench.envs")]
ALLOWED: set[tuple[str, str]] = set()  # (importer, imported) upward edges kept on purpose, with a reason each


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[0] in ("envs", "methods"):  # installed as h2g_bench.envs / h2g_bench.methods
        parts = ["h2g_bench", *parts]
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for d in ("h2g_bench", "envs", "methods") for p in (ROOT / d).rglob("*.py")}


def _imports(name: str, path: Path, known: set[str]) -> set[str]:
    out: set[str] = set()
    package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(package[: len(package) - node.level + 1] + ([base] if base else []))
            targets = [base] + [f"{base}.{a.name}" for a in node.names]
        else:
            continue
        out |= {t for t in targets if t in known and t != name and t != "h2g_bench"}
    return out


def _layer(name: str) -> int:
    best = max((p for p in LAYERS if name == p or name.startswith(p + ".")), key=len, default=None)
    assert best is not None, f"{name} has no layer: add it to LAYERS in tests/test_layers.py"
    return LAYERS[best]


def _graph() -> dict[str, set[str]]:
    mods = _modules()
    return {m: _imports(m, p, set(mods)) for m, p in mods.items()}


def test_every_module_has_a_layer():
    for m in _graph():
        if m != "h2g_bench":
            _layer(m)


def test_imports_only_go_down():
    up = sorted((a, b, _layer(a), _layer(b)) for a, deps in _graph().items() if a != "h2g_bench" for b in deps
                if _layer(b) > _layer(a) and (a, b) not in ALLOWED)
    assert not up, "upward imports:\n" + "\n".join(f"  {a} (layer {la}) → {b} (layer {lb})" for a, b, la, lb in up)


def test_forbidden_edges():
    bad = [(a, b) for a, deps in _graph().items() for b in deps for fa, fb in FORBIDDEN
           if (a == fa or a.startswith(fa + ".")) and (b == fb or b.startswith(fb + "."))]
    assert not bad, bad


def test_no_import_cycles():
    graph = _graph()
    graph.pop("h2g_bench", None)  # the root package only selects the GL backend and registers the env ids
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    cycles: list[list[str]] = []

    def visit(v: str) -> None:  # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                cycles.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    assert not cycles, cycles


def test_the_checker_sees_lazy_and_relative_imports(tmp_path):
    """The walker must count imports inside functions and relative imports (else it could pass blind)."""
    mods = _modules()
    deps = _imports("h2g_bench.runner", mods["h2g_bench.runner"], set(mods))
    assert "h2g_bench.sim.executor" in deps  # imported inside run_episode
    cos = _imports("h2g_bench.methods.cosmoh2g.method", mods["h2g_bench.methods.cosmoh2g.method"], set(mods))
    assert "h2g_bench.methods.cosmoh2g.config" in cos  # `from .config import ...`
