"""Value types of the IR board emulator: its error, wire faults, ground truth, counters.

:class:`FaultConfig` configures the wire faults of
:class:`hardware.ir_emulator.IRBoardEmulator`, :class:`EmittedFrame` is the
ground truth of one frame it produced (with its fate on the wire),
:class:`EmulatorStats` its counters, :class:`EmulatorError` the error for an
unusable configuration. All are importable from :mod:`hardware.ir_emulator`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from hardware.irframe import Frame
from twin.errors import TwinInputError

Fate = Literal["sent", "corrupted", "dropped", "unsent"]


class EmulatorError(TwinInputError):
    """An emulator configured with unusable rates, noise, faults or calibrations."""


def _prob(value: float, name: str) -> float:
    v = float(value)
    if not (math.isfinite(v) and 0.0 <= v <= 1.0):
        raise EmulatorError(f"{name} must be a probability in [0, 1], got {value}")
    return v


def _nonneg(value: float, name: str) -> float:
    v = float(value)
    if not (math.isfinite(v) and v >= 0.0):
        raise EmulatorError(f"{name} must be a finite number >= 0, got {value}")
    return v


@dataclass(frozen=True)
class FaultConfig:
    """Wire faults, per frame (probabilities) and scheduled (trial seconds).

    ``garbage``: random bytes (1..``garbage_max_bytes``, any value) before a frame;
    ``bitflip``: one bit of the frame (delimiter included) inverted;
    ``truncate``: the frame cut short, its delimiter lost; ``drop``: the frame
    never sent; ``stale_bytes_on_open``: bytes of the last frames from before the
    reset delivered right after the host opens the port (as a USB-serial bridge
    can); ``reset_at_s``/``unplug_at_s``: times of board resets / unplugs, each
    unplug lasting ``unplug_for_s``.
    """

    garbage: float = 0.0
    garbage_max_bytes: int = 40
    bitflip: float = 0.0
    truncate: float = 0.0
    drop: float = 0.0
    stale_bytes_on_open: int = 0
    reset_at_s: tuple[float, ...] = ()
    unplug_at_s: tuple[float, ...] = ()
    unplug_for_s: float = 0.5

    def __post_init__(self) -> None:
        for name in ("garbage", "bitflip", "truncate", "drop"):
            _prob(getattr(self, name), name)
        if self.garbage + self.bitflip + self.truncate + self.drop > 1.0:
            raise EmulatorError("fault probabilities must add up to at most 1")
        if not 1 <= self.garbage_max_bytes <= 4096:
            raise EmulatorError(
                f"garbage_max_bytes must be in 1..4096, got {self.garbage_max_bytes}"
            )
        if not 0 <= self.stale_bytes_on_open <= 4096:
            raise EmulatorError(
                f"stale_bytes_on_open must be in 0..4096, got {self.stale_bytes_on_open}"
            )
        for t in (*self.reset_at_s, *self.unplug_at_s):
            _nonneg(t, "fault time (s)")
        _nonneg(self.unplug_for_s, "unplug_for_s")


@dataclass(frozen=True)
class EmittedFrame:
    """Ground truth of one frame the board produced.

    ``boot``: how many times the board had booted (1 = first); ``t_s``: trial
    time of the sample (s since the emulator started); ``forces_n``: the source's
    forces; ``fate``: ``sent`` intact, ``corrupted`` (bit flip / truncation),
    ``dropped`` (fault) or ``unsent`` (no host, unplugged, or buffer full).
    """

    boot: int
    t_s: float
    frame: Frame
    forces_n: tuple[float, ...]
    fate: Fate


@dataclass(frozen=True)
class EmulatorStats:
    """Counters of an emulator run."""

    frames: int
    sent: int
    corrupted: int
    dropped: int
    unsent: int
    garbage_bursts: int
    banners: int
    boots: int
    unplugs: int
    host_opens: int

    def to_dict(self) -> dict[str, int]:
        """JSON-ready form."""
        return dict(self.__dict__)
