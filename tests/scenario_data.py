"""Scenario data for the tests: a base scenario with some keys changed."""

from __future__ import annotations

import copy
import json
from typing import Any


def merged(base: dict[str, Any], **sections: Any) -> dict[str, Any]:
    """A copy of ``base`` with each section's keys merged in.

    A value of None deletes the key; a section given as something other than a
    dict replaces it whole.
    """
    data = copy.deepcopy(base)
    for name, keys in sections.items():
        if not isinstance(keys, dict):
            data[name] = keys
            continue
        sec = data.setdefault(name, {})
        for key, value in keys.items():
            if value is None:
                sec.pop(key, None)
            else:
                sec[key] = value
    return data


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(type(v))


def dump_toml(data: dict[str, Any]) -> str:
    """A scenario dict as TOML: top-level scalars first, then one [section] per table."""
    lines = [f"{k} = {_toml_value(v)}" for k, v in data.items() if not isinstance(v, dict)]
    for name, sec in data.items():
        if isinstance(sec, dict):
            lines.append(f"\n[{name}]")
            lines.extend(f"{k} = {_toml_value(v)}" for k, v in sec.items())
    return "\n".join(lines) + "\n"
