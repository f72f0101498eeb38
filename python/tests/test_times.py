"""frametree.times: every accepted time and duration form, exactly, and the rejected ones."""

import datetime as dt

import numpy as np
import pytest

from frametree import times

UTC = dt.timezone.utc


def test_int_and_numpy_integers_are_nanoseconds():
    assert times.to_ns(0) == 0
    assert times.to_ns(-5) == -5
    assert times.to_ns(1_700_000_000_123_456_789) == 1_700_000_000_123_456_789
    assert times.to_ns(np.int64(42)) == 42
    assert type(times.to_ns(np.uint32(7))) is int


def test_aware_datetimes_convert_exactly_in_any_zone():
    t = dt.datetime(2024, 2, 29, 12, 30, 15, 123456, tzinfo=UTC)
    want = 1709209815_123456_000
    assert times.to_ns(t) == want
    plus2 = dt.timezone(dt.timedelta(hours=2))
    assert times.to_ns(t.astimezone(plus2)) == want
    # Before the epoch, too.
    assert times.to_ns(dt.datetime(1969, 12, 31, 23, 59, 59, 999999, tzinfo=UTC)) == -1_000


def test_naive_datetime_is_utc():
    assert times.to_ns(dt.datetime(1970, 1, 1, 0, 0, 1)) == 1_000_000_000
    assert times.to_ns(dt.datetime(2024, 2, 29, 12, 30, 15, 123456)) == 1709209815_123456_000


@pytest.mark.parametrize("unit,value,want", [
    ("ns", 1_700_000_000_123_456_789, 1_700_000_000_123_456_789),
    ("us", 1_700_000_000_123_456, 1_700_000_000_123_456_000),
    ("ms", 1_700_000_000_123, 1_700_000_000_123_000_000),
    ("s", 1_700_000_000, 1_700_000_000_000_000_000),
    ("m", 2, 120_000_000_000),
    ("h", -1, -3_600_000_000_000),
    ("D", 1, 86_400_000_000_000),
    ("W", 1, 7 * 86_400_000_000_000),
])
def test_datetime64_of_every_fixed_unit(unit, value, want):
    assert times.to_ns(np.datetime64(value, unit)) == want


def test_datetime64_months_years_and_multiples():
    assert times.to_ns(np.datetime64("1970-02", "M")) == 31 * 86_400 * 10**9
    assert times.to_ns(np.datetime64("1971", "Y")) == 365 * 86_400 * 10**9
    assert times.to_ns(np.datetime64("2024-02-29T12:30:15.123456789")) == 1709209815_123456789
    assert times.to_ns(np.array([3], dtype="datetime64[10ms]")[0]) == 30_000_000
    # Finer than nanoseconds rounds toward minus infinity.
    assert times.to_ns(np.datetime64(1_999, "ps")) == 1
    assert times.to_ns(np.datetime64(-1, "ps")) == -1


def test_rejected_times():
    with pytest.raises(TypeError, match="float"):
        times.to_ns(1.5)
    with pytest.raises(TypeError, match="float"):
        times.to_ns(np.float64(1.0))
    with pytest.raises(TypeError, match="bool"):
        times.to_ns(True)
    with pytest.raises(TypeError, match="str"):
        times.to_ns("2024-01-01")
    with pytest.raises(ValueError, match="NaT"):
        times.to_ns(np.datetime64("NaT"))
    with pytest.raises(ValueError, match="int64"):
        times.to_ns(1 << 63)
    with pytest.raises(ValueError, match="int64"):
        times.to_ns(np.datetime64(10**7, "D"))
    with pytest.raises(TypeError, match="stamp"):
        times.to_ns(object(), "stamp")


def test_many_times_from_arrays_and_sequences():
    ns = np.array([1, 2, 3], dtype=np.int64)
    assert times.to_ns_list(ns) == [1, 2, 3]
    assert times.to_ns_list(np.array([1, 2], dtype="datetime64[s]")) == [10**9, 2 * 10**9]
    assert times.to_ns_list(np.array([5], dtype="datetime64[ns]")) == [5]
    mixed = [7, dt.datetime(1970, 1, 1, 0, 0, 1, tzinfo=UTC), np.datetime64(3, "ms")]
    assert times.to_ns_list(mixed) == [7, 10**9, 3_000_000]
    with pytest.raises(ValueError, match="1-D"):
        times.to_ns_list(np.zeros((2, 2), dtype=np.int64))
    with pytest.raises(TypeError, match="dtype float64"):
        times.to_ns_list(np.zeros(2))
    with pytest.raises(ValueError, match="NaT"):
        times.to_ns_list(np.array(["NaT"], dtype="datetime64[s]"))
    with pytest.raises(TypeError, match=r"stamps\[1\]"):
        times.to_ns_list([1, 2.0])


def test_durations():
    assert times.duration_ns(5) == 5
    assert times.duration_ns(dt.timedelta(seconds=1, microseconds=2)) == 1_000_002_000
    assert times.duration_ns(dt.timedelta(days=-1)) == -86_400 * 10**9
    assert times.duration_ns(np.timedelta64(3, "ms")) == 3_000_000
    assert times.duration_ns(np.timedelta64(2, "h")) == 7_200 * 10**9
    with pytest.raises(ValueError, match="fixed length"):
        times.duration_ns(np.timedelta64(1, "M"))
    with pytest.raises(TypeError, match="float"):
        times.duration_ns(0.5)
    with pytest.raises(ValueError, match="NaT"):
        times.duration_ns(np.timedelta64("NaT"))


def test_results_back_to_datetime():
    ns = 1709209815_123456_789
    d = times.to_datetime(ns)
    assert d == dt.datetime(2024, 2, 29, 12, 30, 15, 123456, tzinfo=UTC)
    assert d.tzinfo is not None
    assert times.to_datetime(-1) == dt.datetime(1969, 12, 31, 23, 59, 59, 999999, tzinfo=UTC)
    assert times.to_datetime64(ns) == np.datetime64(ns, "ns")
    # A round trip through datetime keeps microseconds.
    assert times.to_ns(times.to_datetime(ns)) == ns - 789
