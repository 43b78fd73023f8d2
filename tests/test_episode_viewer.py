"""``h2g-bench data show ID --viewer``: the episode in 3-D over time, as one self-contained HTML file."""

from __future__ import annotations

import re

import numpy as np
import pytest

from h2g_bench.cli import main
from h2g_bench.episode_viewer import MAX_FRAMES, ViewerError, episode_figure, umi_index, write_viewer

EPISODE = "test-000-00"


def test_the_umi_frame_follows_the_hand_grasp_to_grasp_and_release_to_release():
    args = ((10, 40), (4, 70), 50, 80)
    assert [umi_index(t, *args) for t in (0, 10, 40, 49)] == [0, 4, 70, 79]
    assert 4 < umi_index(25, *args) < 70


def test_the_figure_animates_hand_object_and_gripper_and_shows_tracked_beside_true_poses(smoke):
    ep = smoke.load(EPISODE)
    assert "object_pose_end" in ep.truth  # revision 4 stores a tracker's report beside the truth
    fig = episode_figure(ep)
    names = [t.name for t in fig.data]
    assert names[:3] == ["hand (observed)", "object (true pose)", "UMI gripper"]
    assert {"start (as tracked)", "target (as tracked)", "target (true)"} <= set(names)
    assert 2 <= len(fig.frames) <= MAX_FRAMES
    last = fig.frames[-1].data[0]
    np.testing.assert_allclose(np.c_[last.x, last.y, last.z], np.asarray(ep.arrays["hand_points"], float)[-1])
    # revisions <= 3 stored exact poses only: nothing "as tracked" to show
    for k in ("object_pose_start", "object_pose_end"):
        ep.arrays[k] = ep.truth.pop(k)
    assert "start (as tracked)" not in [t.name for t in episode_figure(ep).data]


def test_the_cli_writes_the_viewer_and_says_where_without_a_display(smoke_root, tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    out = tmp_path / "ep.html"
    assert main(["data", "show", EPISODE, "--dataset", str(smoke_root), "--viewer", "--out", str(out)]) == 0
    assert "no display" in capsys.readouterr().out
    html = out.read_text()
    assert "Plotly.newPlot" in html and len(html) > 1_000_000  # the library embedded: it works offline
    assert not re.search(r"<script[^>]+src=", html)
    with pytest.raises(ViewerError, match="html"):
        write_viewer(None, tmp_path / "ep.png")
