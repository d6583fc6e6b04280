"""Reading a scenario file: its bytes to a TOML document, and its top-level sections checked.

This needs nothing but the standard library and the error classes, so that the
command line reports a missing file, a TOML syntax error, a file that is not
UTF-8 or an unknown section at once, before CasADi and pint are loaded.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from tiremodel.errors import ScenarioError, suggest

__all__ = ["SECTIONS", "check_sections", "read_toml"]

SECTIONS: dict[str, tuple[str, ...] | None] = {
    "name": None,
    "description": None,
    "tire": None,  # checked by TireParameters.from_mapping
    "vehicle": ("mass", "wheel_inertia", "normal_force", "drag_area", "air_density", "grade"),
    "rig": ("speed", "wheel_speed", "normal_force"),
    "initial": ("speed", "wheel_speed"),
    "input": ("torque", "mu_static", "mu_kinetic"),
    "simulation": ("stop_time", "output_step", "stop_when", "reltol"),
    "controller": None,  # checked by the controller that reads it
    "measurement": None,  # checked by the controller's sensors (mpc.measurement)
    "optimal_control": None,  # checked by the optimal control problem that reads it
    "expect": None,  # checked by tiremodel.expect
}
"""The top-level keys of a scenario; a tuple names a section's keys, None leaves them to its reader."""


def read_toml(path: str | Path) -> dict[str, Any]:
    """The TOML document of a scenario file.

    Raises
    ------
    ScenarioError
        Naming the file: missing, a directory, unreadable, not UTF-8, a TOML syntax error.
    """
    file = str(path)
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ScenarioError("no such file", file) from None
    except IsADirectoryError:
        raise ScenarioError("is a directory, not a scenario file", file) from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"TOML syntax error: {exc}", file) from None
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"is not UTF-8 text (byte {exc.object[exc.start]:#04x} at offset {exc.start}); save "
                            "the scenario as UTF-8", file) from None
    except OSError as exc:
        raise ScenarioError(f"cannot be read: {exc.strerror}", file) from None


def check_sections(data: Mapping[str, Any], file: str) -> None:
    """Every top-level key is a known section, the sections are tables, and the keys of the sections whose
    keys are fixed here are known.

    Raises
    ------
    ScenarioError
        Naming the key, with the nearest known one.
    """
    for key, value in data.items():
        if key not in SECTIONS:
            raise ScenarioError(f"{key}: unknown section or key" + suggest(key, SECTIONS), file, key)
        allowed = SECTIONS[key]
        if allowed is not None or key in ("tire", "controller", "measurement", "optimal_control", "expect"):
            if not isinstance(value, dict):
                raise ScenarioError(f"{key}: must be a table [{key}], not {type(value).__name__}", file, key)
        for name in value if allowed is not None else ():
            if allowed is not None and name not in allowed:
                raise ScenarioError(f"{key}.{name}: unknown key" + suggest(name, allowed), file, f"{key}.{name}")
