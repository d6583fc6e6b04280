"""The shipped scenario library, installed with the package: ``traction/``, ``braking/``, ``characterisation/``.

>>> library_path("braking/optimal_dry.toml").is_file()
True
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["FOLDERS", "library_path", "shipped_scenarios"]

FOLDERS = ("traction", "braking", "characterisation")
"""The folders of the shipped library."""


def library_path(name: str = "") -> Path:
    """The installed library's directory, or the shipped scenario ``name`` in it (``"braking/optimal_dry.toml"``)."""
    root = Path(__file__).resolve().parent
    return root / name if name else root


def shipped_scenarios() -> list[Path]:
    """Every shipped scenario file, sorted."""
    root = library_path()
    return sorted(p for folder in FOLDERS for p in (root / folder).glob("*.toml"))
