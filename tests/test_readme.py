"""The README's Python example runs as written, and its two commands exist as documented."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()

pytestmark = pytest.mark.filterwarnings("ignore:Event support is experimental")


def test_python_example_runs(monkeypatch):
    code = re.search(r"## From Python\n\n```python\n(.*?)```", README, re.S)
    assert code is not None
    monkeypatch.chdir(ROOT)
    scope: dict = {}
    exec(compile(code.group(1), "README.md", "exec"), scope)
    run = scope["run"]
    assert len(run) == 2001
    assert [e.reason for e in run.mode_changes][:2] == ["lock", "breakaway"]  # braking breaks traction


def test_the_two_commands_are_there():
    blocks = re.findall(r"```bash\n(.*?)\n```", README, re.S)
    assert blocks[0].startswith("pip install . && tiremodel simulate scenarios/")
    assert blocks[1] == 'pip install ".[test]" && python -m pytest -q'
    scenario = blocks[0].split("tiremodel simulate ")[1].split()[0]
    assert (ROOT / scenario).is_file()
