"""The three layers import only downwards: tiremodel <- mpc <- scenarios (the design card's top level).

Checked twice, independently: statically, every import statement of every
module (at the top, in a function, under TYPE_CHECKING: anywhere) parsed with
``ast``; and dynamically, the modules a fresh interpreter has loaded after
``import tiremodel`` and ``import tiremodel, mpc``.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LAYERS = ("tiremodel", "mpc", "scenarios")
"""From the bottom up: a module may import its own layer and those before it."""


def _imports(path: Path) -> list[tuple[int, str]]:
    """(line, top-level package) of every absolute import in a module, wherever it is written."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found.extend((node.lineno, alias.name.split(".")[0]) for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.append((node.lineno, node.module.split(".")[0]))
    return found


def _modules(layer: str) -> list[Path]:
    return sorted((ROOT / layer).rglob("*.py"))


@pytest.mark.parametrize("layer", LAYERS[:2])
def test_no_module_imports_a_layer_above_its_own(layer):
    above = set(LAYERS[LAYERS.index(layer) + 1:])
    bad = [f"{path.relative_to(ROOT)}:{line} imports {name}" for path in _modules(layer)
           for line, name in _imports(path) if name in above]
    assert _modules(layer) and not bad, bad


def test_the_static_check_sees_imports_inside_functions(tmp_path):
    module = tmp_path / "m.py"
    module.write_text("def f():\n    from scenarios.cli import main\n    import mpc.braking\n")
    assert _imports(module) == [(2, "scenarios"), (3, "mpc")]


def _loaded(code: str) -> list[str]:
    out = subprocess.run([sys.executable, "-c", f"{code}\nimport json, sys\nprint(json.dumps(sorted(sys.modules)))"],
                         capture_output=True, text=True, check=True, cwd=ROOT)
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize(("code", "forbidden"), [("import tiremodel", ("mpc", "scenarios")),
                                                  ("import tiremodel, mpc", ("scenarios",))],
                         ids=["tiremodel", "tiremodel+mpc"])
def test_importing_a_layer_loads_nothing_above_it(code, forbidden):
    loaded = _loaded(code)
    assert code.split()[-1] in loaded or "mpc" in loaded
    above = [m for m in loaded if m.split(".")[0] in forbidden]
    assert not above, above


def test_python_m_tiremodel_is_the_console_script():
    out = subprocess.run([sys.executable, "-m", "tiremodel", "--version"], capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0 and out.stdout.startswith("tiremodel ")
