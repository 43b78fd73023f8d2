"""``h2g-bench report``: the static results site, built from real rows on ``smoke`` and opened in
headless Chromium (Debian's ``chromium``; ``make test`` installs it where it can)."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import tempfile

import pytest

from h2g_bench.results_site import SiteError, write_site
from h2g_bench.runner import RunSpec, run

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
# the flags a closed, headless machine needs (no sandbox as root, no network chatter, no GPU)
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync", "--enable-logging=stderr",
         "--v=0", "--virtual-time-budget=5000"]


def open_in_chromium(url: str) -> tuple[str, list[str]]:
    """(the DOM after the page's scripts ran, the console messages it logged)."""
    with tempfile.TemporaryDirectory() as profile:
        p = subprocess.run([CHROMIUM, *FLAGS, f"--user-data-dir={profile}", "--dump-dom", url],
                           capture_output=True, text=True, timeout=120)
    return p.stdout, [line for line in p.stderr.splitlines() if ":CONSOLE" in line]


@pytest.fixture(scope="module")
def site(smoke, tmp_path_factory):
    runs = tmp_path_factory.mktemp("runs")
    eids = smoke.episode_ids("test")
    for method in ("oracle", "noop"):
        run(RunSpec(method=method, suite="smoke", split="test", seed=0, dataset_root=str(smoke.root)),
            episodes=eids, out=runs, executor="inline", progress=False)
    out = tmp_path_factory.mktemp("site")
    return runs, out, write_site(runs, out, suite="smoke", dataset=smoke, gallery_per_method=2, progress=False)


def test_the_site_shows_every_method_and_a_gallery_replayed_as_its_rows_ran(site):
    runs, out, index = site
    html = index.read_text()
    for method in ("oracle", "noop"):
        assert f">{method}" in html
    videos = re.findall(r'(?:src)="(gallery/[^"]+)"', html)
    assert len(videos) >= 3 and all((out / v).stat().st_size > 1000 for v in videos)  # oracle: successes only
    for v in videos:
        replay = json.loads((out / (v + ".json")).read_text())
        assert "status" in replay and "success" in replay
    assert "the replay reached another outcome" not in html  # every replay agrees with its row
    assert "Table 2" in html and "<table" in html.split('id="paper"')[1]  # the paper tables, as HTML


def test_the_gallery_replays_a_training_seed_twin_from_its_own_weights(smoke, tmp_path):
    """A twin's rows (``dit-train-seed1``: dit retrained with seed 1) replay from the folder holding the
    weights they name, not from the method's default checkpoint, and the replay agrees with the row."""
    from h2g_bench.registry import get_method_class

    folder = get_method_class("dit").checkpoint_dir / "dit-train-seed1-cpu-mini"
    runs = tmp_path / "runs"
    run(RunSpec(method="dit", suite="smoke", split="test", seed=0, dataset_root=str(smoke.root),
                checkpoint=str(folder), label="dit-train-seed1"),
        episodes=smoke.episode_ids("test")[:1], out=runs, executor="inline", progress=False)
    index = write_site(runs, tmp_path / "site", suite="smoke", dataset=smoke, gallery_per_method=1, progress=False)
    html = index.read_text()
    videos = re.findall(r'src="(gallery/dit-train-seed1/[^"]+)"', html)
    assert len(videos) == 1 and "no gallery" not in html
    assert "the replay reached another outcome" not in html


def test_a_site_without_rows_of_the_suite_is_an_error_naming_what_to_run(site, tmp_path):
    runs, _, _ = site
    with pytest.raises(SiteError, match="h2g-bench run"):
        write_site(runs, tmp_path, suite="mini", gallery_per_method=0)


@pytest.mark.skipif(CHROMIUM is None, reason="Debian's chromium is not installed (make test installs it as root)")
def test_the_site_renders_in_chromium_without_console_errors_and_sorts_on_request(site):
    _, _, index = site
    dom, console = open_in_chromium(index.as_uri())
    assert console == []
    assert "<svg" in dom and 'id="lb-test"' in dom
    first = lambda d: re.search(r'id="lb-test".*?<tbody>\s*<tr>\s*<td data-sort="([^"]+)"', d, re.S).group(1)  # noqa: E731
    assert first(dom) == "oracle"  # the default order: SR, best first
    dom, console = open_in_chromium(index.as_uri() + "#sort=lb-test:3:asc")  # column 3 is SR
    assert console == [] and 'data-sorted="lb-test"' in dom
    assert first(dom) == "noop"
