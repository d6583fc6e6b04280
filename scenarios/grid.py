"""The grid of a sweep: ``--grid KEY=VALUES`` parsed, its cases in the Cartesian product, a serpentine order.

KEY names a scenario section and field (``tire.static_friction_coefficient``,
``initial.speed``, ``optimal_control.max_brake_torque``); VALUES are separated
by commas and may carry units (``initial.speed=36 km/h,72 km/h``). Keys joined
by ``:`` make one axis that steps them together, a value of each per step
(``tire.static_friction_coefficient:tire.kinetic_friction_coefficient=0.3:0.2,0.9:0.7``).

Sweeping the static friction coefficient alone (fixed friction model) moves the
kinetic coefficient with it, at the scenario's ratio mu_k/mu_s: a road's
friction level scales both, and the tire's rule mu_k < mu_s (tire-model.md,
section 1) would otherwise reject every case below the scenario's mu_k. Put the
kinetic coefficient on the grid to sweep it yourself.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from typing import Any

from tiremodel.errors import ScenarioError
from tiremodel.options import FrictionModel
from tiremodel.scenario import Scenario

__all__ = ["Axis", "KINETIC", "STATIC", "case_name", "follows_static", "parse_grid", "serpentine", "settings"]


def _split(text: str) -> list[str]:
    """Split at the commas outside brackets (``[0, 1] m`` stays one value)."""
    parts, depth, cur = [], 0, ""
    for ch in text:
        depth += (ch in "[{(") - (ch in "]})")
        if ch == "," and depth == 0:
            parts.append(cur)
            cur = ""
        else:
            cur += ch
    return [*parts, cur]


def _value(text: str) -> Any:
    """A grid value as TOML would give it: a bool, an int, a float, or the text (a quantity with its unit)."""
    low = text.lower()
    if low in ("true", "false"):
        return low == "true"
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


Axis = tuple[tuple[str, ...], list[tuple[Any, ...]]]
"""One axis of a study's grid: its keys and, per step, one value for each key."""


def parse_grid(specs: Sequence[str], file: str = "") -> list[Axis]:
    """``["KEY=v1,v2", "K1:K2=a1:b1,a2:b2", ...]`` as axes ``[((KEY,), [(v1,), (v2,)]), ((K1, K2), [...])]``.

    An axis of several keys joined by ``:`` steps them together, one value of
    each per step (``tire.static_friction_coefficient:tire.kinetic_friction_coefficient=0.3:0.2,0.9:0.7``).

    Raises
    ------
    ScenarioError
        A spec without ``=``, a key given twice, an empty value, or a step
        with more or fewer values than the axis has keys.
    """
    grid: list[Axis] = []
    seen: set[str] = set()
    for spec in specs:
        head, sep, values = spec.partition("=")
        keys = tuple(k.strip() for k in head.split(":"))
        name = head.strip()
        if not sep or not all(keys):
            raise ScenarioError(f"--grid {spec!r}: expected KEY=VALUES, such as initial.speed=10,20,30", file, name)
        for key in keys:
            if key in seen:
                raise ScenarioError(f"--grid {key}: given twice", file, key)
            seen.add(key)
        steps = []
        for text in _split(values):
            parts = tuple(t.strip() for t in text.split(":"))
            if not all(parts):
                raise ScenarioError(f"--grid {name}: {values!r} has an empty value", file, name)
            if len(parts) != len(keys):
                raise ScenarioError(f"--grid {name}: {text.strip()!r} has {len(parts)} values for {len(keys)} keys",
                                    file, name)
            steps.append(tuple(_value(t) for t in parts))
        grid.append((keys, steps))
    return grid


def settings(grid: list[Axis], idx: tuple[int, ...]) -> list[tuple[str, Any]]:
    """The (key, value) pairs of the case at grid index ``idx``."""
    return [pair for (keys, steps), i in zip(grid, idx) for pair in zip(keys, steps[i])]


def serpentine(sizes: Sequence[int]) -> Iterator[tuple[int, ...]]:
    """Every index tuple of a grid, each differing from the one before in one index, by one."""
    if not sizes:
        yield ()
        return
    rest = list(serpentine(sizes[1:]))
    for i in range(sizes[0]):
        for tail in rest if i % 2 == 0 else reversed(rest):
            yield (i, *tail)


def case_name(grid: list[Axis], idx: tuple[int, ...]) -> str:
    return " ".join(f"{key}={value}" for key, value in settings(grid, idx))


STATIC, KINETIC = "tire.static_friction_coefficient", "tire.kinetic_friction_coefficient"


def follows_static(scn: Scenario, grid: list[Axis]) -> float | None:
    """The ratio mu_k/mu_s the kinetic coefficient keeps when a study sweeps only the static one.

    A road's friction level scales both coefficients: when the grid sets
    ``tire.static_friction_coefficient`` and not the kinetic one (fixed
    friction model), the kinetic coefficient follows at the scenario's ratio.
    None when the rule does not apply.
    """
    keys = {key for keys, _ in grid for key in keys}
    if STATIC not in keys or KINETIC in keys or scn.tire.friction_model is not FrictionModel.FIXED:
        return None
    return scn.tire.kinetic_friction_coefficient / scn.tire.static_friction_coefficient


