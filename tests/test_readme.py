"""The README's Python example runs as written, and its two commands exist as documented."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()

pytestmark = pytest.mark.filterwarnings("ignore:Event support is experimental")


def test_python_example_runs_from_any_directory_and_prints_what_it_computes(tmp_path):
    code = re.search(r"## From Python\n\n```python\n(.*?)```", README, re.S)
    assert code is not None
    script = tmp_path / "example.py"
    script.write_text(code.group(1))
    proc = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""  # no CasADi warning, no IDAS message
    lines = proc.stdout.splitlines()
    assert len(lines) == 5
    assert lines[0].startswith("3001 rows; at t = 3 s: V_x = ")
    assert "breakaway" in lines[1]
    assert re.fullmatch(r"energy balance closes to \d\.\d\de-\d\d J", lines[2])
    assert lines[3] == "friction limits at N = 4000 N: F_s = 3200 N, F_k = 2400 N"  # floats, not DMs
    assert lines[4].startswith("panic stop: 2001 rows, events ['lock', 'breakaway']")


def test_the_two_commands_are_there():
    blocks = re.findall(r"```bash\n(.*?)\n```", README, re.S)
    assert blocks[0].startswith("pip install . && tiremodel simulate scenarios/")
    assert blocks[1] == 'pip install ".[test]" && python -m pytest -q'
    scenario = blocks[0].split("tiremodel simulate ")[1].split()[0]
    assert (ROOT / scenario).is_file()
