"""The committed leaderboard/ is exactly what its committed rows regenerate (issue 6)."""

from pathlib import Path

from h2g_bench.leaderboard import write_leaderboard

ROOT = Path(__file__).resolve().parent.parent / "leaderboard"


def test_committed_tables_regenerate_byte_for_byte(tmp_path):
    rows = sorted((ROOT / "runs").rglob("*.jsonl"))
    assert rows, "leaderboard/runs/ holds the committed result rows"
    written = write_leaderboard(ROOT / "runs", tmp_path, plots=False)
    for path in written.values():
        committed = ROOT / path.name
        assert committed.exists(), f"{committed} is missing; regenerate with `h2g-bench leaderboard`"
        assert path.read_bytes() == committed.read_bytes(), f"{committed.name} differs from its rows"


def test_the_rebuild_tool_covers_every_committed_run_and_shipped_checkpoint():
    """tools/rebuild_results.py must reproduce everything committed, so a revision switch misses nothing."""
    import importlib.util

    from h2g_bench.registry import available_methods, get_method_class

    spec = importlib.util.spec_from_file_location("rebuild", ROOT.parent / "tools" / "rebuild_results.py")
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    planned = {f"{label or method}__{split}__seed0.jsonl" for method, split, label, _ in tool.RUNS}
    committed = {f.name for f in (ROOT / "runs" / "mini").glob("*__seed0.jsonl")}
    assert planned == committed
    trained = {Path(out).resolve() for _m, out, _x in tool.TRAIN}
    shipped = set()
    for name in available_methods():
        cls = get_method_class(name)
        if getattr(cls, "learned", False) and cls.__module__.startswith("h2g_bench.methods."):
            shipped.add(cls.shipped_checkpoint().resolve())
    assert shipped and shipped == trained
