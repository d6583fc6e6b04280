"""pytest collects scenario files: every ``*.toml`` with an ``[expect]`` section is a test item.

Registered through the ``pytest11`` entry point (``tiremodel-scenarios``), so
``pytest scenarios/`` runs the shipped library, and ``pytest path/to/mine/``
a team's own scenarios, beside their unit tests. The item's id is the file
name; it runs the scenario as ``tiremodel run`` does (an optimal-control
scenario is judged on its hybrid replay) and fails with each measured figure
beside its bound. A bad file is an error naming the file and the key. Disable
with ``-p no:tiremodel-scenarios``.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import pytest

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = ["ScenarioFailed", "ScenarioFile", "ScenarioItem", "pytest_collect_file"]


class ScenarioFailed(Exception):
    """A scenario's ``[expect]`` failed, or the file is bad or its solver failed: the lines to show."""


def _is_scenario(path: Path) -> bool:
    """A TOML file with an ``[expect]`` table (or one that does not parse but has an ``[expect]`` line)."""
    try:
        text = path.read_bytes()
    except OSError:
        return False
    try:
        return isinstance(tomllib.loads(text.decode("utf-8")).get("expect"), dict)
    except (UnicodeDecodeError, tomllib.TOMLDecodeError):
        return b"\n[expect]" in b"\n" + text


def pytest_collect_file(file_path: Path, parent: pytest.Collector) -> pytest.Collector | None:
    """Collect ``*.toml`` scenario files that have an ``[expect]``."""
    if file_path.suffix == ".toml" and _is_scenario(file_path):
        return ScenarioFile.from_parent(parent, path=file_path)
    return None


class ScenarioFile(pytest.File):
    """A scenario file: one item, named by the file."""

    def collect(self) -> list[pytest.Item]:
        return [ScenarioItem.from_parent(self, name=self.path.name)]


class ScenarioItem(pytest.Item):
    """Run one scenario and judge its ``[expect]``."""

    def runtest(self) -> None:
        from .runner import run_file

        run = run_file(self.path)
        self.user_properties.append(("figures", run.figures))
        if run.status == "error":
            raise ScenarioFailed(run.message)
        if run.status == "fail":
            raise ScenarioFailed("\n".join(run.checks))

    def repr_failure(self, excinfo: pytest.ExceptionInfo[BaseException], style: Any = None) -> str:
        if isinstance(excinfo.value, ScenarioFailed):
            return f"{self.path}:\n{excinfo.value}"
        return str(super().repr_failure(excinfo))

    def reportinfo(self) -> tuple[Path, int, str]:
        return self.path, 0, f"scenario {self.name}"
