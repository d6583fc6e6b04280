"""Scenario data for the tests: a base scenario with some keys changed."""

from __future__ import annotations

import copy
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
