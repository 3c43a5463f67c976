"""Replay timing as a pure function: rate, fast, loop, key and kind filters, on an injected clock."""

from __future__ import annotations

import io

import pytest
from hypothesis import given
from hypothesis import strategies as st
from recording_support import recording_of, system_samples

from services.recorder.reading import RecordedSample, read_samples
from services.recorder.replay import replay, schedule
from services.recorder.writer import SampleKind

pytestmark = pytest.mark.unit

T0 = 1_700_000_000_000_000_000
MS = 1_000_000


class FakeClock:
    """Time that passes only when replay waits (or a slow publisher says so); stops after ``budget`` waits."""

    def __init__(self, budget: int | None = None) -> None:
        self.now = 5_000 * MS
        self.budget = budget
        self.waits: list[int] = []

    def now_ns(self) -> int:
        return self.now

    def wait_ns(self, duration_ns: int) -> bool:
        self.waits.append(duration_ns)
        if self.budget is not None:
            self.budget -= 1
            if self.budget < 0:
                return False
        self.now += max(0, duration_ns)
        return True


def recorded(offsets_ms, key="tbsnav/r/k", kind=SampleKind.PUT) -> list[RecordedSample]:
    return [
        RecordedSample(key, str(i).encode(), T0 + o * MS, T0 + o * MS, kind) for i, o in enumerate(offsets_ms)
    ]


def run(samples, clock, **options):
    sent: list[tuple[int, RecordedSample]] = []
    stats = replay(samples, lambda s: sent.append((clock.now_ns(), s)), clock=clock, **options)
    return sent, stats


@pytest.mark.parametrize(
    ("rate", "expected"), [(1.0, [0, 100, 350, 1000]), (2.0, [0, 50, 175, 500]), (0.5, [0, 200, 700, 2000])]
)
def test_samples_go_at_their_recorded_pace_times_the_rate(rate, expected):
    clock = FakeClock()
    start = clock.now
    sent, stats = run(recorded([0, 100, 350, 1000]), clock, rate=rate)
    assert [(t - start) // MS for t, _ in sent] == expected
    assert [s.payload for _, s in sent] == [b"0", b"1", b"2", b"3"]
    assert (stats.published, stats.passes, stats.stopped, stats.max_late_ns) == (4, 1, False, 0)


def test_fast_sends_everything_at_once_in_order():
    clock = FakeClock()
    start = clock.now
    sent, _ = run(recorded([0, 100, 350, 1000]), clock, fast=True)
    assert [t for t, _ in sent] == [start] * 4 and [s.payload for _, s in sent] == [b"0", b"1", b"2", b"3"]


def test_loop_starts_over_after_the_last_sample():
    clock = FakeClock()
    start = clock.now
    samples = recorded([0, 100, 300])
    sent, stats = run(samples, clock, loop=True, passes=3)
    assert [(t - start) // MS for t, _ in sent] == [0, 100, 300, 300, 400, 600, 600, 700, 900]
    assert stats.passes == 3 and stats.published == 9


def test_loop_goes_on_until_the_clock_says_stop():
    clock = FakeClock(budget=10)
    sent, stats = run(lambda: iter(recorded([0, 10])), clock, loop=True)
    assert len(sent) == 10 and stats.stopped and stats.passes == 5


def test_key_and_kind_filters_choose_and_the_timeline_starts_at_the_first_chosen():
    samples = sorted(
        recorded([0, 500], key="tbsnav/r/world")
        + recorded([200, 300], key="tbsnav/r/pose")
        + recorded([250], key="tbsnav/r/alive/x", kind=SampleKind.ALIVE),
        key=lambda s: s.log_time_ns,
    )
    clock = FakeClock()
    start = clock.now
    sent, _ = run(samples, clock, keys="tbsnav/*/pose")
    assert [(s.key, (t - start) // MS) for t, s in sent] == [("tbsnav/r/pose", 0), ("tbsnav/r/pose", 100)]
    sent, _ = run(samples, FakeClock())
    assert SampleKind.ALIVE not in {s.kind for _, s in sent}  # liveliness is the services' own
    sent, _ = run(samples, FakeClock(), kinds=[SampleKind.ALIVE])
    assert [s.key for _, s in sent] == ["tbsnav/r/alive/x"]


def test_a_slow_publisher_delays_but_never_skips():
    clock = FakeClock()
    start = clock.now
    sent: list[int] = []

    def slow(sample: RecordedSample) -> None:
        sent.append((clock.now - start) // MS)
        clock.now += 250 * MS  # publishing takes 250 ms

    stats = replay(recorded([0, 100, 200, 1000]), slow, clock=clock)
    assert sent == [0, 250, 500, 1000]  # behind, then back on the recorded timeline
    assert stats.published == 4 and stats.max_late_ns == 300 * MS


def test_bad_options_are_refused():
    with pytest.raises(ValueError, match="rate"):
        list(schedule(recorded([0]), rate=0))
    with pytest.raises(ValueError, match="rate"):
        list(schedule(recorded([0]), rate=float("nan")))
    with pytest.raises(ValueError, match="looping needs"):
        replay(iter(recorded([0])), print, loop=True, clock=FakeClock())


@given(st.lists(st.integers(0, 10**12), min_size=1, max_size=50), st.floats(0.01, 100))
def test_schedule_is_the_log_time_offset_over_the_rate(log_times, rate):
    samples = [RecordedSample("k", b"", t, t) for t in log_times]
    due = [d for d, _ in schedule(samples, rate=rate)]
    assert due == [max(0, round((t - log_times[0]) / rate)) for t in log_times]
    assert all(d == 0 for d, _ in schedule(samples, rate=rate, fast=True))


def test_a_recording_replays_from_its_file_with_its_recorded_gaps():
    samples = system_samples()
    recording = recording_of(samples)
    clock = FakeClock()
    start = clock.now
    sent, stats = run(lambda: read_samples(io.BytesIO(recording)), clock, rate=10.0)
    gaps = [(s.receive_ns - samples[0].receive_ns) // 10 for s in samples]
    assert [t - start for t, _ in sent] == gaps
    assert [s.payload for _, s in sent] == [s.payload for s in samples]
    assert stats.published == len(samples)
