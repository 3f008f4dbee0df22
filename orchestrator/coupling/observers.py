"""Response channels and the observers that record them.

A *channel* is one scalar response history with a public name (docs/interfaces.md):
``bridge.span{s}.mid.{z,az,y,ay,roll}``, ``car{i}.body.{y,roll,yaw,z,pitch,ay,aroll,ayaw,az,apitch}``,
``car{i}.bogie{j}.*`` (same ten), ``car{i}.wheelset{k}.{Fz,Fy,Mx}`` (total wheel forces on the rail,
wheelset inertia included). :func:`channel_catalogue` lists them with unit, description and the
FMI variable they come from.

Observers are notified by a coupling algorithm (``on_start``, ``on_step``, ``on_finish``); the
algorithm never writes files. :class:`Recorder` copies the selected channels into preallocated
arrays with one fancy index per signal block per step.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from .variables import BODY_OUTPUTS, MONITOR_NAMES, N_WHEELSETS, ChannelAddress

__all__ = ["ChannelSpec", "channel_catalogue", "SignalBoard", "Observer", "Recorder"]


@dataclass(frozen=True)
class ChannelSpec:
    """One response channel.

    Parameters
    ----------
    name : str
        Public name, e.g. ``"car1.body.az"``.
    unit : str
        SI unit, e.g. ``"m/s^2"``.
    description : str
    source : str
        Which subsystem provides it: ``"bridge"`` or ``"car{i}"``.
    variable : str
        The FMI output it is read from, e.g. ``"body.az"``.
    address : ChannelAddress, optional
        Where it lives (:class:`~orchestrator.coupling.variables.ChannelAddress`), what the
        engines index by; ``None`` for a derived channel (an index computed from others).
    """

    name: str
    unit: str
    description: str
    source: str
    variable: str
    address: ChannelAddress | None = None


#: Unit and meaning of each quantity; the quantities and their order come from the kernels
#: (bridge monitors ``MONITOR_NAMES``, body outputs ``BODY_OUTPUTS``).
_BRIDGE_TEXT = {
    "z": ("m", "vertical deflection of the section centroid at mid-span, positive up"),
    "az": ("m/s^2", "vertical acceleration of the section centroid at mid-span"),
    "y": ("m", "lateral deflection of the section centroid at mid-span"),
    "ay": ("m/s^2", "lateral acceleration of the section centroid at mid-span"),
    "roll": ("rad", "torsion (roll) angle of the section at mid-span"),
}
_BODY_TEXT = {
    "y": ("m", "lateral displacement"),
    "roll": ("rad", "roll angle"),
    "yaw": ("rad", "yaw angle"),
    "z": ("m", "vertical displacement, positive up"),
    "pitch": ("rad", "pitch angle"),
    "ay": ("m/s^2", "lateral acceleration"),
    "aroll": ("rad/s^2", "roll acceleration"),
    "ayaw": ("rad/s^2", "yaw acceleration"),
    "az": ("m/s^2", "vertical acceleration"),
    "apitch": ("rad/s^2", "pitch acceleration"),
}
#: Channel order of the wheel forces (the public catalogue's, not the kernel's buffer order).
_WHEEL_FORCES = (
    ("Fz", "N", "wheel load on the rail, positive down, wheelset inertia included"),
    ("Fy", "N", "lateral force on the rail along +y, wheelset inertia included"),
    ("Mx", "N*m", "moment on the rail about +x, wheelset inertia included"),
)
_BODIES = (("body", 1, "car body"), ("bogie", 1, "front bogie"), ("bogie", 2, "rear bogie"))


def _address(subsystem: str, car: int, index: int, suffix: str) -> ChannelAddress:
    """The address of a body or bridge quantity named like its FMI output (``"az"``)."""
    accel = suffix.startswith("a") and suffix[1:] in _BODY_TEXT
    return ChannelAddress(subsystem, car, index, suffix[1:] if accel else suffix,
                          2 if accel else 0)


def channel_catalogue(n_cars: int, n_spans: int) -> dict[str, ChannelSpec]:
    """Every channel of a train of ``n_cars`` on ``n_spans`` spans, by name (stable order).

    Parameters
    ----------
    n_cars, n_spans : int

    Returns
    -------
    dict of str to ChannelSpec
    """
    out: dict[str, ChannelSpec] = {}

    def add(address: ChannelAddress, unit: str, description: str) -> None:
        out[address.name] = ChannelSpec(address.name, unit, description, address.instance,
                                        address.variable, address)

    for s in range(1, n_spans + 1):
        for suffix in MONITOR_NAMES:
            unit, text = _BRIDGE_TEXT[suffix]
            add(_address("bridge", 0, s, suffix), unit, f"span {s}: {text} [{unit}]")
    for i in range(1, n_cars + 1):
        for subsystem, j, label in _BODIES:
            for suffix in BODY_OUTPUTS:
                unit, text = _BODY_TEXT[suffix]
                add(_address(subsystem, i, j, suffix), unit,
                    f"car {i}, {label}: {text} at its centre of gravity [{unit}]")
        for k in range(1, N_WHEELSETS + 1):
            for quantity, unit, text in _WHEEL_FORCES:
                add(ChannelAddress("wheelset", i, k, quantity), unit,
                    f"car {i}, wheelset {k}: {text} [{unit}]")
    return out


class SignalBoard:
    """Live signal blocks of a running system, and where each channel sits in them.

    Parameters
    ----------
    blocks : mapping of str to ndarray
        Arrays the algorithm keeps current (read through FMI ports), e.g. ``"bridge"`` → monitor
        outputs ``(n_monitors,)``, ``"vehicles"`` → vehicle outputs ``(n_cars, n_outputs)``.
    index : mapping of str to (str, int)
        Channel name → (block name, flat index into the block).
    """

    def __init__(self, blocks: Mapping[str, np.ndarray], index: Mapping[str, tuple[str, int]]):
        self.blocks = dict(blocks)
        self.index = dict(index)


class Observer:
    """Base class: notified by a coupling algorithm; override what you need."""

    def on_start(self, board: SignalBoard, n_instants: int) -> None:
        """Called once before step 1, with the values at ``t_0`` already in ``board``."""

    def on_step(self, n: int) -> None:
        """Called after step ``n`` (the board holds the values at ``t_n``; ``n = 0`` at start)."""

    def on_finish(self) -> None:
        """Called once after the last step."""


def _common_base(blocks) -> tuple[np.ndarray, dict[int, int]] | None:
    """``(flat base, {id(block): element offset})`` when every block is a C-contiguous float64
    view into one C-contiguous array (the co-simulation keeps all its outputs in one), else
    ``None``."""
    root, offsets = None, {}
    for block in blocks:
        if id(block) in offsets:
            continue
        base = block
        while isinstance(base.base, np.ndarray):
            base = base.base
        if not (block.flags.c_contiguous and base.flags.c_contiguous
                and block.dtype == base.dtype == np.float64):
            return None
        if root is None:
            root = base
        elif base is not root:
            return None
        offsets[id(block)] = (block.__array_interface__["data"][0]
                              - base.__array_interface__["data"][0]) // block.itemsize
    return None if root is None else (root.reshape(-1), offsets)


class Recorder(Observer):
    """Records channels into preallocated arrays.

    Parameters
    ----------
    channels : sequence of str
        Channel names to record (must be on the board).

    Attributes
    ----------
    data : ndarray, shape (n_channels, n_instants)
        The recorded histories, row ``j`` for ``channels[j]``.
    """

    def __init__(self, channels: Sequence[str]):
        if not channels:
            raise ValueError("channels must name at least one channel")
        self.channels = tuple(channels)
        self.data = np.zeros((0, 0))
        self._plan: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []

    def on_start(self, board: SignalBoard, n_instants: int) -> None:
        missing = [c for c in self.channels if c not in board.index]
        if missing:
            raise KeyError(f"channels not provided by this system: {missing}")
        self.data = np.zeros((n_instants, len(self.channels)))
        self._plan = []
        self._gather = None
        shared = _common_base(board.blocks[board.index[c][0]] for c in self.channels)
        if shared is not None:
            # every block is a view into one array: one gather per step, straight into the row
            base, offsets = shared
            flat = np.array([offsets[id(board.blocks[board.index[c][0]])] + board.index[c][1]
                             for c in self.channels], dtype=np.intp)
            self._gather = (base, flat, list(self.data))
        else:
            for block in sorted({board.index[c][0] for c in self.channels}):
                rows = [j for j, c in enumerate(self.channels) if board.index[c][0] == block]
                flat = np.array([board.index[self.channels[j]][1] for j in rows], dtype=np.intp)
                arr = board.blocks[block]
                self._plan.append((arr.reshape(-1), np.array(rows, dtype=np.intp), flat))
        self.on_step(0)

    def on_step(self, n: int) -> None:
        if self._gather is not None:
            base, flat, rows = self._gather
            np.take(base, flat, out=rows[n])
            return
        row = self.data[n]
        for flat_block, rows, flat in self._plan:
            row[rows] = flat_block[flat]

    @property
    def histories(self) -> np.ndarray:
        """Recorded histories, shape (n_channels, n_instants)."""
        return self.data.T
