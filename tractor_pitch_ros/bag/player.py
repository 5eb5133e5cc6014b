"""
The ROS-free playback core of ``bag_replay``: schedule, rate, loop, pause, step, filters.

The player maps bag time (the recorded receive timestamps, ns) to wall time
(``now_ns``, a monotonic clock) through a :class:`PlaybackClock`:
``wall = wall_anchor + (bag - bag_anchor) / rate``, re-anchored whenever the rate changes,
playback pauses or resumes, a message is stepped, or a loop restarts. Each message is
published when the wall clock reaches its scheduled time: the player waits on a condition
variable until ``spin_margin`` before the deadline (so pause, resume, step, set-rate and stop
take effect at once) and busy-spins the rest, because a plain sleep overshoots by up to
0.3 ms at the 99th percentile here while spinning the last fraction of a millisecond hits
the deadline within microseconds.

Semantics follow ``ros2 bag play`` (Jazzy):

- ``start_offset_s`` skips that much bag time from the bag's first message;
  ``playback_duration_s`` (``None``: to the end) limits the bag time played after it; every
  loop replays the same window and restarts the bag clock at its beginning.
- ``delay_s`` waits that much wall time once, before the first message.
- Topic selection: a topic plays if no include filter is given, or it is named in
  ``topics`` or matches ``topics_regex`` (``re.search``, like ``ros2 bag play -e``); then
  topics named in ``exclude_topics`` or matching ``exclude_regex`` are dropped.
- Filters and ``remap`` compare names as absolute ones: ``imu`` (as the simulator records
  it) and ``/imu`` are the same topic, and regexes see ``/imu``.
- ``remap`` maps recorded names to published names (applied after selection).
- ``step()`` publishes the next message at once while paused (``ros2 bag play``'s
  ``play_next``) and moves the bag clock to its timestamp; it does nothing while playing.

Injectable ``now_ns`` and ``wait`` make the timing testable without DDS or real time.
"""

from __future__ import annotations

import itertools
import os
import re
import threading
import time
from dataclasses import dataclass, field
from typing import Callable, Iterable, Iterator, Mapping, Sequence

from tractor_pitch_ros.core.errors import ParameterError

Message = tuple[str, str, int, bytes]
"""
One message to play, as the bag reader yields it: recorded topic name, type, bag
timestamp (ns) and the stored CDR bytes."""

Source = Callable[[int, int | None], Iterator[Message]]
"""``source(start_ns, stop_ns)``: the selected topics' messages with ``start <= t < stop``."""

Publish = Callable[[str, bytes], None]
"""``publish(recorded_topic, rawdata)``: sends one message (the caller applies the remap)."""

NS = 1_000_000_000

SPIN_MARGIN_S = 4e-4
"""
How long before a deadline the player stops waiting and spins (sleep overshoot p99 here is
0.1-0.3 ms on an idle core)."""


@dataclass(frozen=True)
class PlayOptions:
    """
    Playback options, the same set as node parameters and command-line options.

    All times are seconds (bag time, except ``delay_s`` which is wall time).
    """

    rate: float = 1.0
    loop: bool = False
    start_offset_s: float = 0.0
    delay_s: float = 0.0
    playback_duration_s: float | None = None
    start_paused: bool = False
    topics: tuple[str, ...] = ()
    topics_regex: str = ''
    exclude_topics: tuple[str, ...] = ()
    exclude_regex: str = ''
    remap: Mapping[str, str] = field(default_factory=dict)
    clock_hz: float = 0.0

    def __post_init__(self) -> None:
        check_rate(self.rate)
        for name in ('start_offset_s', 'delay_s', 'clock_hz'):
            value = getattr(self, name)
            if not value >= 0.0 or value == float('inf'):
                raise ParameterError(f'{name} must be a finite number >= 0, got {value}')
        if self.playback_duration_s is not None and not 0.0 < self.playback_duration_s:
            raise ParameterError(f'playback_duration_s must be > 0 (or none for the whole '
                                 f'bag), got {self.playback_duration_s}')
        for name in ('topics_regex', 'exclude_regex'):
            try:
                re.compile(getattr(self, name))
            except re.error as err:
                raise ParameterError(f'{name} {getattr(self, name)!r} is not a valid regular '
                                     f'expression: {err}') from err
        for source, target in self.remap.items():
            if not source or not target:
                raise ParameterError(f'remap {source!r} -> {target!r}: both names are needed')

    def selects(self, topic: str) -> bool:
        """Return whether a recorded topic plays under the include and exclude filters."""
        name = absolute(topic)
        included = ((not self.topics and not self.topics_regex)
                    or name in map(absolute, self.topics)
                    or bool(self.topics_regex and re.search(self.topics_regex, name)))
        excluded = (name in map(absolute, self.exclude_topics)
                    or bool(self.exclude_regex and re.search(self.exclude_regex, name)))
        return included and not excluded

    def select(self, topics: Iterable[str]) -> dict[str, str]:
        """Map each recorded topic that plays to its published (remapped) name."""
        remap = {absolute(k): v for k, v in self.remap.items()}
        return {t: remap.get(absolute(t), t) for t in topics if self.selects(t)}


def absolute(topic: str) -> str:
    """Return a topic name as filters compare it: ``imu`` and ``/imu`` are the same."""
    return '/' + topic.lstrip('/')


def check_rate(rate: float) -> float:
    """Validate a playback rate (a finite number > 0) and return it."""
    if not (isinstance(rate, (int, float)) and 0.0 < rate < float('inf')):
        raise ParameterError(f'rate must be a finite number > 0, got {rate}')
    return float(rate)


def set_realtime_priority(priority: int, all_threads: bool = False) -> str:
    """
    Run the calling thread (or every thread of the process) under ``SCHED_FIFO``.

    Returns ``''``, or why not. On a machine whose cores are all busy, a normal thread that
    wakes for its next message may wait for a core for milliseconds (a scheduler tick); a
    real-time one preempts at once. ``all_threads``: threads started earlier (DDS's receive
    threads) do not inherit a policy set later, so each is set. It needs ``CAP_SYS_NICE``
    (root, or ``setcap``); without it the caller goes on under normal scheduling and the
    returned text says so. ``priority`` is 1-99.
    """
    if not 1 <= priority <= 99:
        raise ParameterError(f'realtime priority must be in 1-99, got {priority}')
    try:
        threads = [int(t) for t in os.listdir('/proc/self/task')] if all_threads else [0]
        for tid in threads:
            try:
                os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(priority))
            except ProcessLookupError:  # the thread ended meanwhile
                pass
    except (OSError, AttributeError) as err:  # EPERM without CAP_SYS_NICE; not on Linux
        return f'real-time priority {priority} not granted ({err}); normal scheduling'
    return ''


def parse_remap(rules: Sequence[str]) -> dict[str, str]:
    """Parse ``FROM:=TO`` rules (``ros2 bag play --remap``) into a mapping."""
    remap: dict[str, str] = {}
    for rule in rules:
        source, sep, target = rule.partition(':=')
        if not sep or not source or not target:
            raise ParameterError(f'remap rule {rule!r} is not of the form FROM:=TO')
        remap[source] = target
    return remap


class PlaybackClock:
    """
    Bag time as a function of wall time, with rate, pause and jumps.

    The whole state is one tuple, ``anchor = (bag_ns, wall_ns, rate, paused)``, replaced at
    once by every change: a reader in another thread always sees a consistent state without
    a lock (writers are serialised by the player's lock).
    """

    def __init__(self, now_ns: Callable[[], int], rate: float = 1.0) -> None:
        self._now = now_ns
        self.anchor = (0, now_ns(), check_rate(rate), False)

    @property
    def rate(self) -> float:
        """Return the playback rate."""
        return self.anchor[2]

    @property
    def paused(self) -> bool:
        """Return whether bag time stands still."""
        return self.anchor[3]

    def bag_ns(self) -> int:
        """Return the current bag time, ns."""
        bag, wall, rate, paused = self.anchor
        return bag if paused else bag + int((self._now() - wall) * rate)

    def wall_ns(self, bag_ns: int) -> int:
        """Return the wall time at which bag time ``bag_ns`` is reached (while playing)."""
        bag, wall, rate, _paused = self.anchor
        return wall + int((bag_ns - bag) / rate)

    def jump(self, bag_ns: int) -> None:
        """Make ``bag_ns`` the bag time now."""
        self.anchor = (bag_ns, self._now(), self.rate, self.paused)

    def set_paused(self, paused: bool) -> None:
        """Freeze or unfreeze bag time."""
        if paused != self.paused:
            self.anchor = (self.bag_ns(), self._now(), self.rate, paused)

    def set_rate(self, rate: float) -> None:
        """Change the rate from now on, keeping the current bag time."""
        rate = check_rate(rate)
        self.anchor = (self.bag_ns(), self._now(), rate, self.paused)


@dataclass
class Progress:
    """A snapshot of playback, for the progress line and services."""

    bag_ns: int
    elapsed_ns: int
    duration_ns: int
    rate: float
    paused: bool
    published: int
    loops: int
    finished: bool


class Player:
    """
    Plays messages from a source through a publish callable on the bag's schedule.

    ``run()`` blocks until the end (or ``stop()``); the control methods are thread-safe and
    are meant to be called from other threads (service callbacks) while ``run()`` plays.
    """

    def __init__(self, source: Source, publish: Publish, options: PlayOptions,
                 start_ns: int, end_ns: int, *,
                 now_ns: Callable[[], int] = time.monotonic_ns,
                 wait: Callable[[threading.Condition, float | None], None] | None = None,
                 spin_margin_s: float = SPIN_MARGIN_S, record_lateness: bool = False) -> None:
        self._source = source
        self._publish = publish
        self.options = options
        self._now = now_ns
        self._wait = wait or (lambda cond, timeout: cond.wait(timeout))
        self._margin_ns = int(spin_margin_s * NS)
        self._cond = threading.Condition(threading.RLock())
        self.clock = PlaybackClock(now_ns, options.rate)
        self.clock.set_paused(options.start_paused)
        self.window_start_ns = start_ns + int(round(options.start_offset_s * NS))
        self.window_stop_ns: int | None = None
        self.window_end_ns = end_ns  # the last bag time played, for the progress line
        if options.playback_duration_s is not None:
            self.window_stop_ns = self.window_start_ns + int(round(
                options.playback_duration_s * NS))
            self.window_end_ns = min(end_ns, self.window_stop_ns - 1)
        self.clock.jump(self.window_start_ns)
        self.published = 0
        self.loops = 0
        self.finished = False
        self.lateness_ns: list[int] | None = [] if record_lateness else None
        self._stopped = False
        self._steps = 0

    # --- control (thread-safe) -------------------------------------------------------------

    def _change(self, action: Callable[[], object]) -> object:
        with self._cond:
            result = action()
            self._cond.notify_all()
            return result

    def pause(self) -> None:
        """Freeze playback (and the bag clock)."""
        self._change(lambda: self.clock.set_paused(True))

    def resume(self) -> None:
        """Continue playback from the current bag time."""
        self._change(lambda: self.clock.set_paused(False))

    def toggle_paused(self) -> bool:
        """Pause if playing, resume if paused; return the new paused state."""
        def toggle() -> bool:
            self.clock.set_paused(not self.clock.paused)
            return self.clock.paused
        return bool(self._change(toggle))

    @property
    def paused(self) -> bool:
        """Whether playback is paused."""
        with self._cond:
            return self.clock.paused

    def set_rate(self, rate: float) -> None:
        """Change the playback rate (> 0) from now on."""
        self._change(lambda: self.clock.set_rate(rate))

    def step(self) -> bool:
        """While paused, publish the next message now; False if playing or finished."""
        def request() -> bool:
            if not self.clock.paused or self.finished:
                return False
            self._steps += 1
            return True
        return bool(self._change(request))

    def stop(self) -> None:
        """End ``run()`` as soon as possible."""
        def flag() -> None:
            self._stopped = True
        self._change(flag)

    def bag_ns(self) -> int:
        """Return the current bag time (for ``/clock``), ns."""
        with self._cond:
            return self.clock.bag_ns()

    def progress(self) -> Progress:
        """Return a consistent snapshot of the playback state."""
        with self._cond:
            bag = self.clock.bag_ns()
            duration = max(0, self.window_end_ns - self.window_start_ns)
            # The clock runs on past the last message until the player notices the end.
            return Progress(
                bag_ns=bag, elapsed_ns=min(max(0, bag - self.window_start_ns), duration),
                duration_ns=duration,
                rate=self.clock.rate, paused=self.clock.paused, published=self.published,
                loops=self.loops, finished=self.finished)

    # --- playback ------------------------------------------------------------------------

    def run(self) -> int:
        """Play (after the delay, looping if asked); return the number of messages published."""
        try:
            if self.options.delay_s > 0.0 and not self._sleep_wall(self.options.delay_s):
                return self.published
            while True:
                played = self._play_window()
                with self._cond:
                    if self._stopped or not self.options.loop or played == 0:
                        break
                    self.loops += 1
            return self.published
        finally:
            with self._cond:
                self.finished = True
                self._cond.notify_all()

    def _sleep_wall(self, seconds: float) -> bool:
        """Wait ``seconds`` of wall time unless stopped; False if stopped."""
        deadline = self._now() + int(seconds * NS)
        with self._cond:
            while not self._stopped:
                remaining = deadline - self._now()
                if remaining <= 0:
                    return True
                self._wait(self._cond, remaining / NS)
            return False

    def _play_window(self) -> int:
        """Play the window once; the loop is lean, as it sets the full-speed message rate."""
        messages = iter(self._source(self.window_start_ns, self.window_stop_ns))
        first = next(messages, None)  # opening the storage can take many milliseconds
        if first is None:
            return 0
        with self._cond:
            # Anchor after the first read: the delay, set-up and storage opening are no
            # bag time.
            self.clock.jump(self.window_start_ns)
        played = 0
        publish, now, clock, lateness = self._publish, self._now, self.clock, self.lateness_ns
        for topic, _msgtype, timestamp, data in itertools.chain((first,), messages):
            bag, wall, rate, paused = clock.anchor  # one consistent snapshot, no lock
            if paused or self._stopped:
                late = self._wait_for(timestamp)
            else:
                late = now() - wall - int((timestamp - bag) / rate)
                if late < 0:
                    late = self._wait_for(timestamp)
            if late is None:
                break
            publish(topic, data)
            if lateness is not None:
                lateness.append(late)
            played += 1
            self.published += 1  # only this thread writes it
        return played

    def _wait_for(self, timestamp: int) -> int | None:
        """Block until the message at bag time ``timestamp`` is due; lateness ns, None: stop."""
        cond, now = self._cond, self._now
        with cond:
            while True:
                if self._stopped:
                    return None
                clock = self.clock
                if clock.paused:
                    if self._steps:
                        self._steps -= 1
                        clock.jump(timestamp)
                        return 0
                    self._wait(cond, None)
                    continue
                deadline = clock.wall_ns(timestamp)
                remaining = deadline - now()
                if remaining > self._margin_ns:
                    self._wait(cond, (remaining - self._margin_ns) / NS)
                    continue
                break
        # Spin the last fraction of a millisecond outside the lock (control calls go through).
        while True:
            late = now() - deadline
            if late >= 0:
                return late
