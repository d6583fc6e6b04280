"""Every column of every CSV the tool writes has one entry in scenarios.columns (unit, definition, the function
that computes it), one name keeps one meaning across the trajectory files, and the README shows the table."""

from __future__ import annotations

import csv
import importlib
import inspect
from pathlib import Path

import pytest

from scenarios.cli import main
from scenarios.columns import FILES, markdown
from test_cli import scenario, write

ROOT = Path(__file__).resolve().parents[1]
DRY = ROOT / "scenarios" / "braking" / "optimal_dry.toml"


def _header(path: Path) -> list[str]:
    with open(path, newline="") as fh:
        return next(csv.reader(fh))


def _names(file: str) -> list[str]:
    return [c.name for c in FILES[file]]


def _in_order(header: list[str], names: list[str]) -> bool:
    """Every column of ``header`` has an entry, in the table's order (optional columns may be absent)."""
    positions = [names.index(h) if h in names else -1 for h in header]
    return -1 not in positions and positions == sorted(positions)


@pytest.mark.parametrize("tire", [{}, {"enable_compliance": True, "enable_inertia": True, "I_tire": "0.05 kg*m^2"}],
                         ids=["rigid", "compliance+inertia"])
def test_simulate_writes_only_columns_of_the_table(tmp_path, tire):
    path = write(tmp_path, "scn.toml", scenario(tire=tire))
    out, events = tmp_path / "r.csv", tmp_path / "e.csv"
    assert main(["simulate", str(path), "--out", str(out), "--events", str(events)]) == 0
    header = _header(out)
    assert _in_order(header, _names("RESULT.csv")), header
    assert ("u" in header) == bool(tire) and ("Omega_t" in header) == bool(tire)
    assert _header(events) == _names("EVENTS.csv")


def test_optimize_and_sweep_write_only_columns_of_the_table(tmp_path):
    out = tmp_path / "traj.csv"
    assert main(["optimize", str(DRY), "--out", str(out)]) == 0
    assert _header(out) == _names("TRAJ.csv")
    assert _in_order(_header(tmp_path / "traj.hybrid.csv"), _names("TRAJ.hybrid.csv"))
    table = tmp_path / "sweep.csv"
    # at 20 m/s the case stops short of the file's min_stopping_distance: status fail, exit 1
    assert main(["sweep", str(DRY), "--grid", "initial.speed=20,25", "--out", str(table), "--workers", "1"]) == 1
    header = _header(table)
    assert header[1] == "initial.speed"
    assert header[:1] + header[2:] == [n for n in _names("RESULTS.csv") if n != "<section.key>"]


def test_one_name_has_one_meaning_in_the_trajectory_files():
    seen: dict[str, tuple[str, str]] = {}
    for file in ("RESULT.csv", "TRAJ.csv", "TRAJ.hybrid.csv"):
        for c in FILES[file]:
            if c.name == "T":  # the applied torque, which optimize chose
                continue
            meaning = (c.unit, c.definition)
            assert seen.setdefault(c.name, meaning) == meaning, c.name
    assert "mode" not in _names("TRAJ.csv") and "slip_region" in _names("TRAJ.csv")


@pytest.mark.parametrize("column", [c for cols in FILES.values() for c in cols], ids=lambda c: c.name)
def test_every_entry_names_a_function_that_exists(column):
    """The source's module imports and each named attribute exists (a CasADi function set in __init__ is
    found as ``self.name`` in its class's source)."""
    parts = column.source.split()[0].split(".")
    cut = 1
    while cut < len(parts):  # the longest prefix that is a module
        try:
            importlib.import_module(".".join(parts[:cut + 1]))
        except ImportError:
            break
        cut += 1
    obj = importlib.import_module(".".join(parts[:cut]))
    for attr in parts[cut:]:
        if hasattr(obj, attr):
            obj = getattr(obj, attr)
        else:
            assert inspect.isclass(obj) and f"self.{attr} =" in inspect.getsource(obj), column.source
    assert column.unit and column.definition


def test_the_readme_renders_the_table():
    assert markdown() in (ROOT / "README.md").read_text()
