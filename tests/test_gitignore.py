"""Issue 12 item 15: the README's virtual environment and the console editor's default folder
for saved experiments (`experiments/` next to `./logs`) are ignored by git; run logs too."""

import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.skipif(shutil.which("git") is None, reason="needs git")
@pytest.mark.parametrize(
    "path", [".venv/bin/python", "experiments/mine.edf", "logs/20260101-000000-x/robot1.txt"]
)
def test_is_ignored(path):
    out = subprocess.run(
        ["git", "check-ignore", "-q", "--no-index", path], cwd=ROOT, capture_output=True
    )
    if out.returncode == 128:
        pytest.skip("not a git checkout")
    assert out.returncode == 0, f"{path} is not ignored by git"


def test_the_editor_saves_where_git_ignores(tmp_path):
    """The folder the console lists and saves to is the one .gitignore names."""
    (tmp_path / "experiments").mkdir()
    (tmp_path / "experiments" / "mine.edf").write_text("")
    from gcs.tui.model import experiment_choices

    choices = dict(experiment_choices(tmp_path / "logs"))
    assert choices["mine"] == (tmp_path / "experiments" / "mine.edf").resolve()
    assert "/experiments/" in (ROOT / ".gitignore").read_text().splitlines()
