"""Times and durations for the frametree client.

frametree computes with integer nanoseconds since the Unix epoch (UTC) and never with float
seconds. Every method of the package that takes a time accepts:

* an ``int`` (or numpy integer): nanoseconds since the epoch;
* a :class:`datetime.datetime`: an aware datetime is converted exactly (microsecond
  resolution, as datetime has); a **naive datetime is read as UTC**, not as local time;
* a :class:`numpy.datetime64` of any unit (``"s"``, ``"ms"``, ``"us"``, ``"ns"``, ``"D"``, ...),
  read as UTC, as numpy does; ``NaT`` is rejected.

Floats are rejected: seconds and nanoseconds cannot be told apart from a float, and a float
cannot hold nanoseconds since the epoch exactly.

Results carry times as ``int`` nanoseconds; :func:`to_datetime` turns one into an aware UTC
datetime (rounding down to the microsecond).

Durations (time-to-live, history window, watch intervals) are ``int`` nanoseconds,
:class:`datetime.timedelta` or :class:`numpy.timedelta64`.
"""

from __future__ import annotations

import datetime as _dt
from typing import Any, Iterable, List, Union

import numpy as np

__all__ = [
    "TimeLike",
    "DurationLike",
    "to_ns",
    "to_ns_list",
    "duration_ns",
    "to_datetime",
    "to_datetime64",
    "INT64_MIN",
    "INT64_MAX",
]

TimeLike = Union[int, np.integer, _dt.datetime, np.datetime64]
DurationLike = Union[int, np.integer, _dt.timedelta, np.timedelta64]

INT64_MIN = -(1 << 63)
INT64_MAX = (1 << 63) - 1

_EPOCH = _dt.datetime(1970, 1, 1, tzinfo=_dt.timezone.utc)
_NS_PER_US = 1_000
_NS_PER_S = 1_000_000_000
_NS_PER_DAY = 86_400 * _NS_PER_S

# Nanoseconds in one step of each fixed-length numpy time unit.
_NS_PER_UNIT = {
    "W": 7 * _NS_PER_DAY,
    "D": _NS_PER_DAY,
    "h": 3_600 * _NS_PER_S,
    "m": 60 * _NS_PER_S,
    "s": _NS_PER_S,
    "ms": 1_000_000,
    "us": 1_000,
    "ns": 1,
}


def _check_range(ns: int, what: str) -> int:
    if not INT64_MIN <= ns <= INT64_MAX:
        raise ValueError(f"{what}: {ns} ns does not fit int64 nanoseconds")
    return ns


def _timedelta_ns(d: _dt.timedelta) -> int:
    # Exact integer arithmetic: timedelta holds days, seconds and microseconds.
    return (d.days * 86_400 + d.seconds) * _NS_PER_S + d.microseconds * _NS_PER_US


def _numpy_ns(value: Any, what: str) -> int:
    """Nanoseconds of a numpy datetime64 (since the epoch) or timedelta64, any unit."""
    if np.isnat(value):
        raise ValueError(f"{what}: NaT is not a time")
    unit, count = np.datetime_data(value.dtype)
    if unit in ("Y", "M"):
        # Years and months have no fixed length: numpy converts them to days exactly.
        if isinstance(value, np.timedelta64):
            raise ValueError(f"{what}: a timedelta64 in {unit!r} has no fixed length")
        value = value.astype("datetime64[D]")
        unit, count = "D", 1
    if unit not in _NS_PER_UNIT:
        # Finer than nanoseconds (ps, fs, as): round toward minus infinity to nanoseconds.
        ticks = int(value.astype(np.int64))
        per_ns = {"ps": 1_000, "fs": 1_000_000, "as": 1_000_000_000}[unit]
        return _check_range((ticks * count) // per_ns, what)
    ticks = int(value.astype(np.int64))
    return _check_range(ticks * count * _NS_PER_UNIT[unit], what)


def to_ns(t: TimeLike, what: str = "time") -> int:
    """Nanoseconds since the Unix epoch of `t` (int ns, datetime, numpy.datetime64).

    A naive datetime is read as UTC. `what` names the argument in error messages.
    Raises TypeError for other types (floats included) and ValueError for NaT or a time
    outside int64 nanoseconds.
    """
    if isinstance(t, bool):
        raise TypeError(f"{what}: expected int nanoseconds, datetime or numpy.datetime64, "
                        f"not bool")
    if isinstance(t, np.timedelta64):
        raise TypeError(f"{what}: a numpy.timedelta64 is a duration, not a time")
    if isinstance(t, (int, np.integer)):
        return _check_range(int(t), what)
    if isinstance(t, _dt.datetime):
        if t.tzinfo is None or t.tzinfo.utcoffset(t) is None:
            t = t.replace(tzinfo=_dt.timezone.utc)
        return _check_range(_timedelta_ns(t - _EPOCH), what)
    if isinstance(t, np.datetime64):
        return _numpy_ns(t, what)
    if isinstance(t, (float, np.floating)):
        raise TypeError(f"{what}: a float ({t!r}) is not accepted as a time: give int "
                        f"nanoseconds, a datetime or a numpy.datetime64")
    raise TypeError(f"{what}: expected int nanoseconds, datetime or numpy.datetime64, "
                    f"not {type(t).__name__}")


def to_ns_list(times: Union[Iterable[TimeLike], np.ndarray], what: str = "stamps") -> List[int]:
    """Nanoseconds of many times: a sequence of times, or a numpy array of datetime64 (any
    unit) or of integers (nanoseconds). Returns a list of ints."""
    if isinstance(times, np.ndarray):
        if times.ndim != 1:
            raise ValueError(f"{what}: expected a 1-D array, got shape {times.shape}")
        if times.dtype.kind == "M":
            if np.isnat(times).any():
                raise ValueError(f"{what}: NaT is not a time")
            unit, _ = np.datetime_data(times.dtype)
            if unit == "ns":
                return times.view(np.int64).tolist()
            return [_numpy_ns(v, f"{what}[{i}]") for i, v in enumerate(times)]
        if times.dtype.kind in "iu":
            out = times.tolist()
            for i, v in enumerate(out):
                _check_range(v, f"{what}[{i}]")
            return out
        raise TypeError(f"{what}: expected an array of datetime64 or integer nanoseconds, "
                        f"not dtype {times.dtype}")
    return [to_ns(t, f"{what}[{i}]") for i, t in enumerate(times)]


def duration_ns(d: DurationLike, what: str = "duration") -> int:
    """Nanoseconds of a duration: int ns, datetime.timedelta or numpy.timedelta64."""
    if isinstance(d, bool):
        raise TypeError(f"{what}: expected int nanoseconds, timedelta or numpy.timedelta64, "
                        f"not bool")
    # numpy.timedelta64 is a numpy integer too: it is told apart first.
    if isinstance(d, np.timedelta64):
        return _numpy_ns(d, what)
    if isinstance(d, (int, np.integer)):
        return _check_range(int(d), what)
    if isinstance(d, _dt.timedelta):
        return _check_range(_timedelta_ns(d), what)
    if isinstance(d, (float, np.floating)):
        raise TypeError(f"{what}: a float ({d!r}) is not accepted as a duration: give int "
                        f"nanoseconds, a timedelta or a numpy.timedelta64")
    raise TypeError(f"{what}: expected int nanoseconds, timedelta or numpy.timedelta64, "
                    f"not {type(d).__name__}")


def to_datetime(ns: int) -> _dt.datetime:
    """The aware UTC datetime of `ns` nanoseconds since the epoch, rounded down to the
    microsecond (datetime's resolution)."""
    us, _ = divmod(int(ns), _NS_PER_US)
    return _EPOCH + _dt.timedelta(microseconds=us)


def to_datetime64(ns: int) -> np.datetime64:
    """The numpy.datetime64[ns] of `ns` nanoseconds since the epoch (exact)."""
    return np.datetime64(int(ns), "ns")
