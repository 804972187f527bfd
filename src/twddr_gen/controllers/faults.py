"""Faults as a state: what the controllers do with a sample they cannot use.

The same rules as the C library (``csrc/twddr_control.h``, "faults"), bit for bit: every update
checks its inputs (finite; the sample time > 0) before it uses them and its results before it
stores them, so no integrator, filter or command holds a NaN or an infinity. A bad sample
latches a fault: :attr:`FaultRecord.flags` says which input (the ``FAULT_*`` bits of that
sample), :attr:`FaultRecord.sample` when (the update's index since the last reset, from 0).
While latched a controller commands zero torque (a voltage design 0 V), the planner asks to stop,
and a filter reports NaN; no state moves. Recovery is the caller's: ``reset`` clears it.
"""

from __future__ import annotations

import math

__all__ = ["FAULT_SETPOINT", "FAULT_ALPHA", "FAULT_V", "FAULT_THETA_DOT", "FAULT_ALPHA_DOT", "FAULT_BOUNDS",
           "FAULT_POSE", "FAULT_GYRO", "FAULT_ACCEL", "FAULT_INPUT", "FAULT_STATE", "FAULT_CONFIG", "FAULT_NAMES",
           "FaultRecord", "fault_names", "finite_flags"]

FAULT_SETPOINT = 0x0001  #: v_ref or theta_dot_ref (the planner: the target) not finite
FAULT_ALPHA = 0x0002  #: pitch not finite
FAULT_V = 0x0004  #: forward speed not finite
FAULT_THETA_DOT = 0x0008  #: yaw rate not finite
FAULT_ALPHA_DOT = 0x0010  #: pitch rate not finite
FAULT_BOUNDS = 0x0020  #: a wheel interval not finite
FAULT_POSE = 0x0040  #: the planner's x, y or theta not finite
FAULT_GYRO = 0x0080  #: a gyro reading not finite, at full scale or stuck
FAULT_ACCEL = 0x0100  #: an accelerometer reading not finite or at full scale
FAULT_INPUT = 0x0200  #: a Kalman filter's held command or measurement not finite
FAULT_STATE = 0x0400  #: a result would not be finite: not stored
FAULT_CONFIG = 0x0800  #: the sample time not > 0 and finite

#: The bits' names, in bit order.
FAULT_NAMES: dict[int, str] = {FAULT_SETPOINT: "setpoint", FAULT_ALPHA: "alpha", FAULT_V: "v",
                               FAULT_THETA_DOT: "theta_dot", FAULT_ALPHA_DOT: "alpha_dot", FAULT_BOUNDS: "bounds",
                               FAULT_POSE: "pose", FAULT_GYRO: "gyro", FAULT_ACCEL: "accel", FAULT_INPUT: "input",
                               FAULT_STATE: "state", FAULT_CONFIG: "config"}

_UINT32_MAX = 0xFFFFFFFF
_isfinite = math.isfinite


def fault_names(flags: int) -> tuple[str, ...]:
    """The names of the bits set in ``flags``."""
    return tuple(name for bit, name in FAULT_NAMES.items() if flags & bit)


def finite_flags(pairs: tuple[tuple[float, int], ...]) -> int:
    """The OR of the bits of the values in ``(value, bit)`` pairs that are not finite."""
    bad = 0
    for value, bit in pairs:
        if not _isfinite(value):
            bad |= bit
    return bad


class FaultRecord:
    """A latched fault: ``flags`` (0: none), ``sample`` (its index), ``samples`` (updates since the reset,
    saturating at 2^32 - 1, as the C record's ``uint32_t``)."""

    __slots__ = ("flags", "sample", "samples")

    def __init__(self) -> None:
        self.flags = 0
        self.sample = 0
        self.samples = 0

    def clear(self) -> None:
        """No fault, no sample counted (a reset)."""
        self.flags = self.sample = self.samples = 0

    def latch(self, bad: int, index: int) -> None:
        """Latch ``bad`` (nonzero) at sample ``index`` unless a fault is latched already."""
        if bad and not self.flags:
            self.flags = bad
            self.sample = index

    def count(self, bad: int) -> bool:
        """Count one update and latch ``bad`` at its index; True while a fault is latched."""
        k = self.samples
        if k != _UINT32_MAX:
            self.samples = k + 1
        if bad and not self.flags:
            self.flags = bad
            self.sample = k
        return self.flags != 0

    def this(self) -> int:
        """The index of the update just counted."""
        return _UINT32_MAX if self.samples == _UINT32_MAX else self.samples - 1

    def __bool__(self) -> bool:
        return self.flags != 0

    def __repr__(self) -> str:
        if not self.flags:
            return f"FaultRecord(none, {self.samples} samples)"
        return f"FaultRecord({'|'.join(fault_names(self.flags))} at sample {self.sample})"
