"""
Reading and decoding a bag in a second process, beside the filter (``analyze`` on 2 cores).

The filter is the larger half of ``analyze``'s work and cannot be split; reading the bag,
parsing the CDR and decoding the contract's samples are the other half, and run here in a
forked child process that hands the samples over a pipe in batches. Samples travel as
tuples of Python numbers (``_pack``/``_unpack``): pickling the sample dataclasses with
their numpy arrays costs more than decoding them did. The pipe's buffer bounds what is in
flight, so memory stays constant; the child ignores Ctrl-C (the parent stops it) and any
error it meets is raised again in the parent as the same one-line :class:`BagError`.
"""

from __future__ import annotations

import multiprocessing
import signal
import types
from typing import Any, Callable, Iterable, Iterator

import numpy as np

from tractor_pitch_ros.core.errors import BagError, TractorPitchError
from tractor_pitch_ros.core.measurements import (
    BrakeTorqueSample, GroundSpeedSample, ImuSample, Sample, WheelSlipSample,
    WheelTorqueSample)

BATCH = 256
"""Samples per message on the pipe."""

Producer = Callable[[dict[str, int], Any], Iterable[Sample]]
"""``produce(bad, origin)``: the samples, counting undecodable messages in ``bad`` and
setting ``origin.ns`` (see :func:`tractor_pitch_ros.cli.analyze.bag_samples`)."""


def _pack(sample: Sample) -> tuple:
    """One sample as a flat tuple: kind code, stamps, values (any other type: itself)."""
    if isinstance(sample, ImuSample):
        return (4, sample.stamp_s, sample.stamp_ns, sample.accel_x_m_s2, sample.gyro_y_rad_s,
                sample.pitch_rad)
    if isinstance(sample, BrakeTorqueSample):
        return (1, sample.stamp_s, sample.stamp_ns, *sample.torque_nm.tolist())
    if isinstance(sample, WheelTorqueSample):
        return (0, sample.stamp_s, sample.stamp_ns, *sample.effort_nm.tolist(),
                *sample.velocity_rad_s.tolist())
    if isinstance(sample, WheelSlipSample):
        return (2, sample.stamp_s, sample.stamp_ns, *sample.slip.tolist())
    if isinstance(sample, GroundSpeedSample):
        return (3, sample.stamp_s, sample.stamp_ns, sample.speed_m_s)
    return (5, sample)  # an input without a packed form (pickled whole)


def _unpack(item: tuple) -> Sample:
    kind = item[0]
    if kind == 5:
        return item[1]
    stamp, ns = item[1], item[2]
    if kind == 4:
        return ImuSample(stamp, item[3], item[4], item[5], ns)
    if kind == 1:
        return BrakeTorqueSample(stamp, np.array(item[3:]), ns)
    if kind == 0:
        half = 3 + (len(item) - 3) // 2
        return WheelTorqueSample(stamp, np.array(item[3:half]), np.array(item[half:]), ns)
    if kind == 2:
        return WheelSlipSample(stamp, np.array(item[3:]), ns)
    return GroundSpeedSample(stamp, item[3], ns)


def _child(send: Any, produce: Producer) -> None:
    """Run ``produce``; send ``('samples', (ns, roles), batch)``, then ``('end', bad)``."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    bad: dict[str, int] = {}
    origin = types.SimpleNamespace(ns=None, roles=frozenset())
    try:
        batch: list[tuple] = []
        for sample in produce(bad, origin):
            batch.append(_pack(sample))
            if len(batch) >= BATCH:
                send.send(('samples', (origin.ns, origin.roles), batch))
                batch = []
        send.send(('samples', (origin.ns, origin.roles), batch))
        send.send(('end', bad))
    except TractorPitchError as err:
        send.send(('error', str(err)))
    except BrokenPipeError:  # the parent stopped reading
        pass
    except Exception as err:  # noqa: BLE001 - reported in the parent, in one line
        send.send(('error', f'reading failed: {type(err).__name__}: {err}'))
    finally:
        send.close()


class ForkedSamples:
    """
    ``produce``'s samples, produced in a forked child process that starts at once.

    Iterate over it once; ``bad``, ``origin.ns`` and ``origin.roles`` are filled in as
    ``produce`` fills its own. The child reads ahead while the parent is busy (imports, the
    filter), as far as the pipe holds (enlarged to :data:`PIPE_BYTES` where the system
    allows); :meth:`close` stops it.
    """

    def __init__(self, produce: Producer, bad: dict[str, int], origin: Any) -> None:
        context = multiprocessing.get_context('fork')
        self._receive, send = context.Pipe(duplex=False)
        _enlarge(send.fileno())
        self._child = context.Process(target=_child, args=(send, produce), daemon=True,
                                      name='analyze-reader')
        self._child.start()
        send.close()
        self._bad, self._origin = bad, origin

    def __iter__(self) -> Iterator[Sample]:
        unpack, receive = _unpack, self._receive.recv
        try:
            while True:
                try:
                    message = receive()
                except EOFError:
                    raise BagError('the reader process ended without a word (killed?)') from None
                if message[0] == 'samples':
                    self._origin.ns, self._origin.roles = message[1]
                    for item in message[2]:
                        yield unpack(item)
                elif message[0] == 'end':
                    self._bad.update(message[1])
                    return
                else:
                    raise BagError(message[1])
        finally:
            self.close()

    def close(self) -> None:
        """Stop the child (idempotent)."""
        self._receive.close()
        if self._child.is_alive():
            self._child.terminate()
        self._child.join()


PIPE_BYTES = 1 << 20
"""Pipe buffer asked for (Linux F_SETPIPE_SZ; 1 MiB is the default maximum): ~40 batches."""


def _enlarge(fd: int) -> None:
    try:
        import fcntl
        fcntl.fcntl(fd, getattr(fcntl, 'F_SETPIPE_SZ', 1031), PIPE_BYTES)
    except (ImportError, OSError):
        pass  # the default buffer works too, with less read-ahead
