"""The computation delay of a sampled controller: outputs act ``n`` samples late.

A controller samples its inputs at ``t_k`` and needs time to compute; firmware that writes
its outputs at the next timer tick makes them act at ``t_k + n T_s``. :class:`CommandDelay`
is that pipeline: each call takes the command computed now and returns the one computed
``n`` calls ago (zeros, the state at rest, for the first ``n``). ``n = 0`` returns the
command itself.
"""

from __future__ import annotations

from collections import deque

__all__ = ["CommandDelay"]


class CommandDelay:
    """A pipeline of ``samples`` stages for commands (tuples of floats)."""

    def __init__(self, samples: int, width: int = 2) -> None:
        if not (isinstance(samples, int) and samples >= 0):
            raise ValueError(f"samples = {samples!r} must be an integer >= 0")
        self.samples = samples
        self._queue: deque[tuple[float, ...]] = deque([(0.0,) * width] * samples)

    def __call__(self, command: tuple[float, ...]) -> tuple[float, ...]:
        if not self.samples:
            return command
        self._queue.append(command)
        return self._queue.popleft()
