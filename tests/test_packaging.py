import importlib
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from h2g_bench.cli import main

ROOT = Path(__file__).resolve().parent.parent


def test_envs_and_methods_live_in_the_package_namespace():
    import h2g_bench.envs
    import h2g_bench.methods

    assert Path(h2g_bench.envs.__file__).parent.name == "envs"
    assert Path(h2g_bench.methods.__file__).parent.name == "methods"
    assert importlib.util.find_spec("envs") is None or "site-packages" not in str(importlib.util.find_spec("envs"))


def test_every_subpackage_is_listed_in_pyproject():
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(cfg["packages"])
    dirs = cfg["package-dir"]
    found = set()
    for pkg, d in dirs.items():
        for init in (ROOT / d).rglob("__init__.py"):
            rel = init.parent.relative_to(ROOT / d)
            found.add(".".join([pkg, *rel.parts]) if rel.parts else pkg)
    # sub-packages of a mapped package inherit the mapping but must still be listed for wheels
    assert found <= listed, f"missing from pyproject packages: {sorted(found - listed)}"


def test_version_and_help(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0 and "h2g-bench" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["--help"])
    out = capsys.readouterr().out
    for group in ("data", "train", "run", "leaderboard", "render", "methods"):
        assert group in out


def test_commands_on_bad_input_say_why_and_fail(capsys, tmp_path):
    assert main(["data", "import", str(tmp_path / "nowhere"), "--out", str(tmp_path / "ds")]) == 2
    assert "no episode folders" in capsys.readouterr().err and not (tmp_path / "ds").exists()
    assert main(["train", "--method", "oracle"]) == 2


def test_unknown_method_exits_nonzero_and_lists_methods(capsys):
    assert main(["run", "--method", "nope", "--dataset", "/nonexistent"]) == 2
    assert "oracle" in capsys.readouterr().err


def test_console_script_is_installed():
    exe = Path(sys.executable).parent / "h2g-bench"
    out = subprocess.run([str(exe), "--version"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and out.stdout.startswith("h2g-bench ")


def test_gym_make_without_a_prior_import(smoke_root):
    code = ("import gymnasium as gym, sys; e = gym.make('h2g_bench:H2G-Place-v0', dataset=sys.argv[1]); "
            "o, i = e.reset(seed=0); print(i['episode_id'])")
    out = subprocess.run([sys.executable, "-c", code, str(smoke_root)], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().startswith("test-")


def test_commit_of_names_the_commit_and_marks_edited_code(tmp_path):
    """Rows and checkpoints record the code's commit; a run on edited code must not pass as that commit,
    while rewriting results and shipped weights (what a rebuild does) is not an edit of the code."""
    import shutil

    from h2g_bench.vcs import commit_of

    if shutil.which("git") is None:
        pytest.skip("git is not installed")
    assert commit_of(tmp_path) == ""  # not a checkout (a wheel install): nothing is claimed
    files = {"h2g_bench/a.py": "x = 1\n", "methods/m/checkpoints/c/model.pt": "w\n",
             "leaderboard/runs/r.jsonl": "{}\n", "methods/m/method.py": "y = 1\n"}
    for name, text in files.items():
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text(text)
    git = ["git", "-c", "user.name=t", "-c", "user.email=t@t", "-C", str(tmp_path)]
    subprocess.run([*git, "init", "-q"], check=True)
    subprocess.run([*git, "add", "."], check=True)
    subprocess.run([*git, "commit", "-qm", "a"], check=True)
    sha = subprocess.run([*git, "rev-parse", "--short=12", "HEAD"], capture_output=True, text=True).stdout.strip()
    inside = tmp_path / "h2g_bench"  # the package asks from its own folder
    assert commit_of(inside) == sha
    (tmp_path / "new.txt").write_text("untracked files are not the code\n")
    (tmp_path / "methods/m/checkpoints/c/model.pt").write_text("retrained\n")
    (tmp_path / "leaderboard/runs/r.jsonl").write_text('{"rerun": 1}\n')
    assert commit_of(inside) == sha
    (tmp_path / "methods/m/method.py").write_text("y = 2\n")
    assert commit_of(inside) == sha + "+dirty"
    subprocess.run([*git, "checkout", "-q", "methods/m/method.py"], check=True)
    (tmp_path / "h2g_bench/a.py").write_text("x = 2\n")
    assert commit_of(inside) == sha + "+dirty"
