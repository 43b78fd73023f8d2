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
