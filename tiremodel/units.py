"""Physical values at the boundary: numbers and strings with units, to SI floats.

The toolkit reads values as a user writes them (``"13 in"``, ``"32 psi"``,
``"3000 rpm"``, ``"2 %"``) and works in SI inside. This module holds the one
pint registry of the toolkit, :data:`ureg` (built on first use), and converts with it; everything
it returns is a plain :class:`float` (or a tuple of them), so pint never
reaches the numerics.

A bare number is taken as already in the SI unit of its kind. A string is a
number followed by a unit that pint understands; a string holding only a
number is SI as well.

pint's verdict on a unit expression (its factor to the SI unit of every kind it
has, or why it is rejected) is kept on disk, beside pint's definitions cache,
one memo per installed pint: a unit seen before is converted without importing
pint (0.3 s of a command's start). The memo is pint's own answers, never a
table of ours: it is tied to the installed pint and to this module by a
fingerprint, checked by a checksum, and a memo that is stale, corrupt or
missing is ignored, so pint answers as if there were none.

Pint treats the radian as dimensionless, which would let an angle pass for a
pure number and a frequency pass for an angular velocity (``"1 Hz"`` would
become 1 rad/s, not 2*pi rad/s). The kinds here therefore also count the power
of the angle in a unit: an angular velocity needs an angle per time
(``rad/s``, ``deg/s``, ``rpm``, ``rps`` ...), and every other kind needs no
angle at all.

Examples
--------
>>> to_si("13 in", Kind.LENGTH, "tire_radius")
0.3302
>>> round(to_si("3000 rpm", Kind.ANGULAR_VELOCITY, "w_start"), 6)
314.159265
>>> to_si("2 %", Kind.DIMENSIONLESS, "grade")
0.02
>>> vector_to_si("[0, 60] rpm", Kind.ANGULAR_VELOCITY, "slip_vector")
(0.0, 6.283185307179586)
"""

from __future__ import annotations

import enum
import functools
import hashlib
import importlib.util
import json
import math
import numbers
import os
import re
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .errors import ParameterError

if TYPE_CHECKING:
    import pint

__all__ = ["ureg", "Kind", "to_si", "vector_to_si"]  # noqa: F822 - ureg is the module's __getattr__


PINT_WITH_DASK = True
"""Whether pint, when this module imports it, keeps its optional support for dask arrays of quantities.

pint 0.25 imports ``dask.base`` as it is imported, whenever dask is installed
(0.09 s at idle, a third of pint's import; its main branch defers it,
hgrecco/pint#2265). The command line, whose process makes no dask arrays of
quantities, sets this False before its first conversion, and pint is then
imported as if dask were absent; dask itself imports normally afterwards. A
library user's process keeps pint as pint is.
"""


def _import_pint() -> Any:
    if PINT_WITH_DASK or "pint" in sys.modules or "dask" in sys.modules:
        import pint
    else:
        sys.modules["dask"] = None  # type: ignore[assignment]  # importlib's "not installed"
        try:
            import pint
        finally:
            del sys.modules["dask"]
    return pint


@functools.lru_cache(maxsize=1)
def _registry() -> pint.UnitRegistry:
    """The toolkit's one unit registry, built on first use: pint is loaded only when a value carries a unit
    (a bare number is SI already), so checks that need no unit answer before it loads."""
    registry: pint.UnitRegistry = _cached_registry(_import_pint())
    # The reference page lists inertia in lbm*in^2 and lbm*ft^2; pint spells the
    # avoirdupois pound "lb".
    registry.define("@alias pound = lbm")
    return registry


def cache_home() -> Path:
    """The toolkit's cache directory, ``$XDG_CACHE_HOME/tiremodel`` (``~/.cache/tiremodel``): pint's definitions,
    the memo of its verdicts, and the compiled libraries (:mod:`tiremodel.compiler`)."""
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "tiremodel"


def _cached_registry(pint: Any) -> pint.UnitRegistry:
    """pint's default registry from its definitions cache (a fifth of the time of parsing them).

    The cache lives in the user's cache directory, one per pint version. It is
    written once, into a private directory that is then renamed into place, so
    processes that start together (a sweep's workers) only ever read a whole
    one. Without a usable cache directory the definitions are parsed as usual.
    """
    import shutil
    import tempfile

    base = cache_home()
    cache = base / f"pint-{pint.__version__}"
    try:
        if cache.is_dir():
            return pint.UnitRegistry(cache_folder=str(cache))
        base.mkdir(parents=True, exist_ok=True)
        fresh = Path(tempfile.mkdtemp(prefix=cache.name + ".", dir=base))
        registry = pint.UnitRegistry(cache_folder=str(fresh))
        try:
            os.replace(fresh, cache)
        except OSError:  # another process put its own in place first: keep that one
            shutil.rmtree(fresh, ignore_errors=True)
        return registry
    except OSError:
        return pint.UnitRegistry()


def __getattr__(name: str) -> Any:
    if name == "ureg":  # the registry, as ``tiremodel.units.ureg``
        return _registry()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

_ANGLE = "radian"


def _shape(unit: pint.Unit) -> tuple[Any, float] | None:
    """Dimensionality and power of the angle of ``unit``; None if pint cannot tell.

    The power of the angle is 1 for rad/s and rpm, 0 for Hz and 2 for sr.
    """
    try:
        _, root = _registry().get_root_units(unit)
    except Exception:  # an overflowing power such as km**9999999
        return None
    powers = dict(_registry().Quantity(1.0, root).unit_items())
    return unit.dimensionality, float(powers.get(_ANGLE, 0).real)


class Kind(enum.Enum):
    """A physical kind of value, with its SI unit.

    Each member's value is ``(si_unit, noun, example)``: the unit every value
    of this kind is converted to, the words for it in an error message, and a
    unit to suggest.
    """

    LENGTH = ("m", "a length", "m")
    VELOCITY = ("m/s", "a velocity", "m/s")
    ANGULAR_VELOCITY = ("rad/s", "an angular velocity", "rad/s")
    FORCE = ("N", "a force", "N")
    PRESSURE = ("Pa", "a pressure", "Pa")
    STIFFNESS = ("N/m", "a stiffness", "N/m")
    DAMPING = ("N*s/m", "a damping", "N*s/m")
    INERTIA = ("kg*m^2", "a moment of inertia", "kg*m^2")
    MASS = ("kg", "a mass", "kg")
    TORQUE = ("N*m", "a torque", "N*m")
    TIME = ("s", "a time", "s")
    AREA = ("m^2", "an area", "m^2")
    DENSITY = ("kg/m^3", "a density", "kg/m^3")
    INVERSE_VELOCITY = ("s/m", "an inverse velocity", "s/m")
    INVERSE_VELOCITY_SQUARED = ("(s/m)^2", "an inverse velocity squared", "(s/m)^2")
    ACCELERATION = ("m/s^2", "an acceleration", "m/s^2")
    TORQUE_RATE = ("N*m/s", "a torque rate", "N*m/s")
    FREQUENCY = ("Hz", "a frequency", "Hz")
    DIMENSIONLESS = ("dimensionless", "a dimensionless number", "%")

    def __init__(self, si_unit: str, noun: str, example: str) -> None:
        self.si_unit = si_unit
        self.noun = noun
        self.example = example

    @property
    def unit(self) -> pint.Unit:
        """The SI unit as a pint unit."""
        return _registry().parse_units(self.si_unit)

    @property
    def dimensionality(self) -> pint.util.UnitsContainer:
        """Pint's dimensionality of the kind (``[length]`` for LENGTH)."""
        return self.unit.dimensionality

    @property
    def shape(self) -> tuple[Any, float] | None:
        """Dimensionality and power of the angle (1 for ANGULAR_VELOCITY, else 0)."""
        return _shape(self.unit)


@functools.lru_cache(maxsize=1)
def _other_nouns() -> dict[Any, str]:
    """Shapes that match no kind but deserve a name in an error message."""
    parse = _registry().parse_units
    return {_shape(parse("rad")): "an angle", _shape(parse("Hz")): "a frequency, with no angle"}

_NUMBER = r"[+-]?(?:(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?|inf(?:inity)?|nan)"
_QUANTITY_RE = re.compile(rf"\s*(?P<number>{_NUMBER})\s*(?P<unit>.*?)\s*", re.IGNORECASE)
_LIST_RE = re.compile(r"\s*\[(?P<body>.*)\]\s*(?P<unit>.*?)\s*", re.DOTALL)

_NOT_A_QUANTITY = "is not a number or a quantity with a unit"


class _Rejected(Exception):
    """A value could not be converted; ``rule`` says why, in words."""

    def __init__(self, rule: str) -> None:
        super().__init__(rule)
        self.rule = rule


@functools.lru_cache(maxsize=1)
def _kind_shapes() -> dict[Kind, tuple[pint.Unit, tuple[Any, float] | None]]:
    """The SI unit of every kind, as a pint unit, and its shape (:func:`_shape`), computed once."""
    return {kind: (kind.unit, kind.shape) for kind in Kind}


def _describe(unit: pint.Unit, shape: tuple[Any, float] | None) -> str:
    """Words for the kind of ``unit`` (``"a pressure"``), of shape ``shape``, for an error message."""
    for kind, (_, kind_shape) in _kind_shapes().items():
        if kind_shape == shape:
            return kind.noun
    return _other_nouns().get(shape, f"dimension {unit.dimensionality}") if shape else "an unusable unit"


# -- pint's verdicts, and their memo on disk -------------------------------------------------
@dataclass(frozen=True)
class _Verdict:
    """pint's verdict on one unit expression, for every kind at once.

    Attributes
    ----------
    noun : str or None
        Words for the unit's kind (``"a pressure"``), as in an error message;
        None if pint does not know the unit.
    factors : tuple of (str, float)
        For each kind the unit has (by :class:`Kind` member name), the factor
        that takes a magnitude in the unit to the kind's SI unit, exactly as
        pint computes it; empty if it has none (a unit of no kind, an offset
        unit, a conversion that overflows).
    """

    noun: str | None
    factors: tuple[tuple[str, float], ...] = ()

    def factor(self, unit_text: str, kind: Kind) -> float:
        """The factor to ``kind``'s SI unit, or :class:`_Rejected` saying why there is none."""
        if self.noun is None:
            raise _Rejected(f'has an unknown unit "{unit_text}"')
        for name, factor in self.factors:
            if name == kind.name:
                return factor
        raise _Rejected(f'has unit "{unit_text}" ({self.noun}), expected {kind.noun} such as "{kind.example}"')

    def to_json(self) -> Any:
        return None if self.noun is None else [self.noun, dict(self.factors)]

    @classmethod
    def from_json(cls, raw: Any) -> _Verdict:
        """A verdict as :meth:`to_json` wrote it; ValueError if it is not one."""
        if raw is None:
            return cls(None)
        noun, factors = raw  # ValueError or TypeError if it is not a pair
        if not isinstance(noun, str) or not isinstance(factors, dict):
            raise ValueError("not a verdict")
        for name, factor in factors.items():
            if name not in Kind.__members__ or type(factor) is not float or not math.isfinite(factor):
                raise ValueError("not a verdict")
        return cls(noun, tuple(factors.items()))


def _pint_verdict(unit_text: str) -> _Verdict:
    """pint's verdict on ``unit_text``, from pint itself (imported if it was not)."""
    registry = _registry()
    try:
        unit = registry.parse_units(unit_text)
    except Exception:  # pint raises many types here, tokenize and assert among them
        return _Verdict(None)
    shape = _shape(unit)
    factors = []
    for kind, (si_unit, kind_shape) in _kind_shapes().items():
        if shape is None or shape != kind_shape:
            continue
        try:
            factor = float(registry.Quantity(1.0, unit).to(si_unit).magnitude)
        except Exception:  # offset units, overflowing powers
            continue
        if math.isfinite(factor):
            factors.append((kind.name, factor))
    return _Verdict(_describe(unit, shape), tuple(factors))


_MEMO_FORMAT = 1
_MEMO_LIMIT = 4096
"""The most verdicts the memo keeps (the newest); about 60 bytes each on disk."""


@functools.lru_cache(maxsize=1)
def _memo_path() -> tuple[Path, str] | None:
    """Where the memo of the installed pint lives, and its fingerprint; None if pint's installation is not found.

    Found without importing pint: the fingerprint is the SHA-256 of the lines
    of pint's RECORD that list its package (every file with its hash: not the
    console script, whose first line names the environment), of the content
    of its definition files (``*.txt``: an edit in place is seen), and of this
    module's source (the registry's additions, the kinds and their words).
    Another pint, or a change here, is another fingerprint, and the memo
    written under the old one is ignored; the same pint installed in two
    environments is one fingerprint, so they share one memo.
    """
    try:
        spec = importlib.util.find_spec("pint")
        if spec is None or spec.origin is None:
            return None
        site = Path(spec.origin).parent.parent
        infos = [entry for entry in os.scandir(site) if entry.is_dir() and
                 entry.name.lower().startswith("pint-") and entry.name.endswith(".dist-info")]
        if len(infos) != 1:
            return None
        package = Path(spec.origin).parent
        record = Path(infos[0].path, "RECORD").read_text(encoding="utf-8").splitlines()
        digest = hashlib.sha256("\n".join(sorted(line for line in record
                                                 if line.startswith(package.name + "/"))).encode())
        for entry in sorted(os.scandir(package), key=lambda entry: entry.name):
            if entry.name.endswith(".txt"):
                digest.update(entry.name.encode() + b"\0" + Path(entry.path).read_bytes())
        digest.update(Path(__file__).read_bytes())
        digest.update(str(_MEMO_FORMAT).encode())
    except (OSError, ValueError, ImportError):
        return None
    version = infos[0].name[len("pint-"):-len(".dist-info")]
    return cache_home() / f"pint-{version}.verdicts", digest.hexdigest()


def _read_memo(path: Path, fingerprint: str) -> dict[str, Any]:
    """The verdicts of the memo at ``path``, as written (:meth:`_Verdict.to_json`); empty if it is missing, of
    another fingerprint or corrupt.

    The file is one line of header (its format, the fingerprint and the SHA-256
    of the body), then the body, a JSON object of verdicts. Each is decoded
    when it is looked up (:func:`_verdict`); one that is not a verdict as
    written, whatever the checksum says, is not believed: pint answers for it.
    """
    try:
        header, _, body = path.read_bytes().partition(b"\n")
        head = json.loads(header)
        if (not isinstance(head, dict) or head.get("format") != _MEMO_FORMAT
                or head.get("fingerprint") != fingerprint or head.get("sha256") != hashlib.sha256(body).hexdigest()):
            return {}
        entries = json.loads(body)
        if not isinstance(entries, dict):
            return {}
    except (OSError, ValueError):
        return {}
    return entries


def _write_memo(path: Path, fingerprint: str, memo: Mapping[str, Any]) -> None:
    """Write the memo (verdicts as written) whole into a private file that is then renamed into place (readers see
    the old or the new)."""
    kept = dict(memo)
    # when full, the oldest go first, and of them first the units pint does not know (typing errors)
    for text in sorted(kept, key=lambda text: kept[text] is not None)[:max(0, len(kept) - _MEMO_LIMIT)]:
        del kept[text]
    body = json.dumps(kept, separators=(",", ":")).encode()
    header = json.dumps({"format": _MEMO_FORMAT, "fingerprint": fingerprint,
                         "sha256": hashlib.sha256(body).hexdigest()}).encode()
    import tempfile

    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as file:
            file.write(header + b"\n" + body)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


@functools.lru_cache(maxsize=1)
def _memo() -> dict[str, Any]:
    """The verdicts known without pint, as written: the memo on disk, as read once by this process, and those added
    since."""
    where = _memo_path()
    return _read_memo(*where) if where else {}


def _seed() -> dict[str, Any]:
    """pint's verdicts on what a user most likely writes, computed with the first memo of a pint (once).

    The kinds' own units and examples (``"N*m"``, ``"kg*m^2"``); every unit
    pint defines, alone (names, symbols, aliases: ``"furlong"``, ``"psi"``);
    and every prefix of pint's on the symbols of the units of the kinds
    (``"kg"``, ``"mm"``, ``"kN"``, ``"MPa"``, ``"ms"``). All of them pint's
    own names, none written here. The lists of units and prefixes are pint's
    private attributes: if another pint has them no more, the seed is the
    kinds' units alone.
    """
    registry = _registry()
    texts = dict.fromkeys(text for kind in Kind for text in (kind.si_unit, kind.example))
    try:
        texts.update(dict.fromkeys(registry._units))
        symbols = {registry.get_symbol(unit) for kind in Kind
                   for name, _ in registry.Quantity(1.0, kind.si_unit).unit_items()
                   for _, unit, _ in registry.parse_unit_name(name)}
        prefixes = {text for prefix in registry._prefixes.values() for text in (prefix.symbol, *prefix.aliases)
                    if text}
        texts.update(dict.fromkeys(sorted(prefix + symbol for prefix in prefixes for symbol in symbols)))
    except (AttributeError, TypeError, ValueError):
        pass
    return {text: _pint_verdict(text).to_json() for text in texts}


def seed_memo() -> None:
    """Seed the memo of this pint with :func:`_seed`'s verdicts, once (some 0.3 s; nothing when it holds them).

    Called by the command line once a scenario has been read without error,
    before its real work: a wrong unit's one-line error on a new machine does
    not wait for it.
    """
    where = _memo_path()
    if where is None:
        return
    on_disk = _read_memo(*where)
    if all(kind.si_unit in on_disk for kind in Kind):  # seeded (the seed holds every kind's SI unit)
        return
    try:
        where[0].parent.mkdir(parents=True, exist_ok=True)
        if os.access(where[0].parent, os.W_OK):
            _write_memo(*where, {**_seed(), **on_disk})
    except OSError:
        pass
    _memo.cache_clear()


def _verdict(unit_text: str) -> _Verdict:
    """pint's verdict on ``unit_text``: from the memo if it has it, else from pint, and then remembered."""
    memo = _memo()
    if unit_text in memo:
        try:
            return _Verdict.from_json(memo[unit_text])
        except (TypeError, ValueError):  # not a verdict as written: pint answers, and the memo is mended
            pass
    verdict = _pint_verdict(unit_text)
    where = _memo_path()
    if where is not None:
        try:
            on_disk = _read_memo(*where)  # what other processes added since this one read it
            where[0].parent.mkdir(parents=True, exist_ok=True)
            merged = {**on_disk, **memo}
            merged.pop(unit_text, None)
            merged[unit_text] = verdict.to_json()  # the newest last: the last to go when the memo is full
            _write_memo(*where, merged)
        except OSError:  # no writable cache directory: pint answers every time
            pass
    memo[unit_text] = verdict.to_json()
    return verdict


@functools.lru_cache(maxsize=512)
def _factor(unit_text: str, kind: Kind) -> float:
    """The factor that takes a magnitude in ``unit_text`` to the SI unit of ``kind`` (:class:`_Rejected` if none)."""
    return _verdict(unit_text).factor(unit_text, kind)


def _finite(number: float) -> float:
    if not math.isfinite(number):
        raise _Rejected("is not finite")
    return number


def _number(value: Any) -> float:
    """A bare number (not a bool, not a string) as a finite float."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise _Rejected(_NOT_A_QUANTITY)
    return _finite(float(value))


def _table_number(value: Any) -> float:
    """An element of a ``{"value": [...], "unit": ...}`` table: a number in the table's unit."""
    if isinstance(value, str):
        raise _Rejected('is text, and the table\'s "unit" gives every value\'s unit: write the values as numbers')
    return _number(value)


def _number_text(text: str) -> float:
    """A string holding exactly one number, as a finite float."""
    match = _QUANTITY_RE.fullmatch(text)
    if match is None or match["unit"]:
        raise _Rejected("is not a number")
    return _finite(float(match["number"]))


def _scalar(value: Any, kind: Kind) -> float:
    """Convert one value, a number or a string with a unit, to SI."""
    if not isinstance(value, str):
        return _number(value)
    match = _QUANTITY_RE.fullmatch(value)
    if match is None:
        raise _Rejected(_NOT_A_QUANTITY)
    magnitude = _finite(float(match["number"]))
    if not match["unit"]:
        return magnitude
    return _finite(magnitude * _factor(match["unit"], kind))


def to_si(value: Any, kind: Kind, name: str) -> float:
    """Convert a value as a user writes it to a float in the SI unit of ``kind``.

    Parameters
    ----------
    value : int, float or str
        A number, taken as already in SI, or a string with a number and a
        unit (``"13 in"``, ``"32 psi"``, ``"2 kN/m"``, ``"3000 rpm"``,
        ``"2 %"``); a string with a number alone is SI as well.
    kind : Kind
        The physical kind the value must have.
    name : str
        The parameter or key, for the error message.

    Returns
    -------
    float
        The value in ``kind.si_unit``.

    Raises
    ------
    ParameterError
        If the value is a bool, not a number or string, not finite, has an
        unknown unit or a unit of another kind.

    Examples
    --------
    >>> to_si("90 km/h", Kind.VELOCITY, "speed")
    25.0
    >>> to_si(0.3, Kind.LENGTH, "tire_radius")
    0.3
    """
    try:
        return _scalar(value, kind)
    except _Rejected as err:
        raise ParameterError(name, value, err.rule) from None


def _elements(value: Any, kind: Kind) -> tuple[float, ...]:
    """Convert a vector value to SI; a rejected element names its index."""
    convert: Callable[[Any], float]
    if isinstance(value, Mapping):
        extra = sorted(set(map(str, value)) - {"value", "unit"})
        if extra or "value" not in value:
            raise _Rejected('must be a table with the keys "value" (a list) and optionally "unit"')
        unit = value.get("unit", "")
        if not isinstance(unit, str):
            raise _Rejected('has a "unit" that is not a string')
        items, convert = value["value"], _table_number
    elif isinstance(value, str):
        match = _LIST_RE.fullmatch(value)
        if match is None:
            raise _Rejected('is not a list of numbers such as "[0, 0.5, 1] rad/s"')
        body, unit = match["body"].strip(), match["unit"]
        items = [item.strip() for item in body.split(",")] if body else []
        convert = _number_text if unit else functools.partial(_scalar, kind=kind)  # type: ignore[assignment]
    else:
        items, unit, convert = value, "", functools.partial(_scalar, kind=kind)
    numpy = sys.modules.get("numpy")  # an array can only come from a numpy already imported
    if numpy is not None and isinstance(items, numpy.ndarray) and items.ndim == 1:
        items = items.tolist()
    if isinstance(items, (str, bytes)) or not isinstance(items, Sequence):
        raise _Rejected("is not a list")
    factor = _factor(unit, kind) if unit else 1.0
    converted = []
    for index, item in enumerate(items):
        try:
            converted.append(_finite(convert(item) * factor))
        except _Rejected as err:
            raise _Rejected(f"element {index} ({item!r}) {err.rule}") from None
    return tuple(converted)


def vector_to_si(value: Any, kind: Kind, name: str) -> tuple[float, ...]:
    """Convert a list of values to a tuple of floats in the SI unit of ``kind``.

    Parameters
    ----------
    value : list, str or dict
        A list whose elements are numbers (SI) or strings with units; a string
        holding a list and one unit (``"[0, 0.02, 0.06] rad/s"``); or a table
        ``{"value": [...], "unit": "rpm"}`` whose elements are numbers.
    kind : Kind
        The physical kind of every element.
    name : str
        The parameter or key, for the error message.

    Returns
    -------
    tuple of float
        The elements in ``kind.si_unit``, in order.

    Raises
    ------
    ParameterError
        If the value is not a list in one of these forms, or an element is
        rejected as by :func:`to_si`; the rule names the element's index.

    Examples
    --------
    >>> vector_to_si(["1 rps", 0.5], Kind.ANGULAR_VELOCITY, "slip_vector")
    (6.283185307179586, 0.5)
    >>> vector_to_si({"value": [1, 2], "unit": "%"}, Kind.DIMENSIONLESS, "slip_vector")
    (0.01, 0.02)
    """
    try:
        return _elements(value, kind)
    except _Rejected as err:
        raise ParameterError(name, value, err.rule) from None
