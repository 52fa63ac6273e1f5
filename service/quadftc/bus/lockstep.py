"""The lock-step co-simulation protocol over Zenoh, and what both sides share. The protocol (run
request, who publishes what when, watchdog, real time vs lock-step): docs/wire.md.

The plant side is quadftc.bus.plant_node (PlantRun, PlantNode), the controller side
quadftc.bus.ctrl_node (ControllerRun, OuterNode). Both are written against small protocols
(SteppablePlant here; outer/inner callables) so that any plant (the FMU runner, the numpy
reference model) and any controller can be plugged in.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Protocol, TypeVar, runtime_checkable

import zenoh

from quadftc.bus import codec
from quadftc.bus.codec import CodecError, Reject, RejectCounter
from quadftc.bus.messages import Estimates, RotorCommand, RunRequest
from quadftc.bus.session import summarize_us
from quadftc.plant.interface import Faults, PlantState
from quadftc.types import FloatArray

if TYPE_CHECKING:  # the controller's type; importing it loads CasADi, which a plant process does not need
    from quadftc.control.outer import OuterSample

BLOCK = zenoh.CongestionControl.BLOCK  # lock-step samples must never be dropped


@runtime_checkable
class SteppablePlant(Protocol):
    """What the plant side needs of a plant (plant.runner.FmuPlant and plant.reference.ReferenceQuadrotor have it)."""

    @property
    def k(self) -> int: ...

    def state(self) -> PlantState: ...

    def step(self, rotor_cmd: FloatArray) -> PlantState: ...

    def set_faults(self, faults: Faults) -> None: ...


PlantFactory = Callable[[RunRequest], SteppablePlant]
OuterFn = Callable[[int, float, FloatArray, FloatArray], "OuterSample"]  # (k, t, p, v) -> outer sample
# (k, q, omega, outer sample) -> RotorCommand | rotors (4,) | (RotorCommand | rotors, Estimates | None)
InnerFn = Callable[[int, FloatArray, FloatArray, "OuterSample"], object]
FaultsAt = Callable[[int], Faults]

Message = TypeVar("Message")


def enc(what: codec.Schema | str) -> zenoh.Encoding:
    """The Zenoh encoding of a binary schema (codec.Schema) or of a JSON message ("fault", ...)."""
    return zenoh.Encoding(codec.ENCODING[what] if isinstance(what, codec.Schema) else codec.JSON_ENCODING[what])


class PlantUnavailable(RuntimeError):
    """No plant node answered, or it refused the run request."""


class PlantRefused(PlantUnavailable):
    """A plant node refused a run request; `reason` is its own (e.g. "busy", "plant_error: ...")."""

    def __init__(self, plant: str, run_id: str, reason: str):
        super().__init__(f"plant {plant!r} refused run {run_id!r}: {reason}")
        self.plant, self.run_id, self.reason = plant, run_id, reason


def split_inner(result: object, k: int, t: float) -> tuple[RotorCommand, Estimates | None]:
    """The command (and estimates) in what an inner loop returned: a RotorCommand, rotor thrusts
    (4,), any object with a `rotors` attribute (e.g. service.control's inner sample), or a tuple
    (one of those, Estimates | None)."""
    est: Estimates | None = None
    if isinstance(result, tuple):
        result, est = result
    if isinstance(result, RotorCommand):
        if result.k != k:
            raise ValueError(f"inner loop returned a command for k={result.k} at step {k}")
        return result, est
    # whatever the inner loop gave: RotorCommand checks it and keeps a read-only float copy
    rotors: Any = getattr(result, "rotors", result)
    return RotorCommand(k=k, t=t, rotors=rotors), est


def decode_sample(sample: zenoh.Sample, decode: Callable[[bytes], Message], rejects: RejectCounter) -> Message | None:
    """`decode` of a PUT sample's payload; None (counted in `rejects`) for a DELETE or a bad payload."""
    if sample.kind != zenoh.SampleKind.PUT:
        rejects.add(Reject.kind)
        return None
    try:
        return decode(sample.payload.to_bytes())
    except CodecError as exc:
        rejects.add(exc)
        return None


class Window:
    """Microsecond samples of the current status window and of the whole run."""

    def __init__(self) -> None:
        self.window: list[float] = []
        self.all: list[float] = []

    def add(self, us: float) -> None:
        self.window.append(us)
        self.all.append(us)

    def report(self, whole: bool) -> dict[str, float]:
        out = summarize_us(self.all if whole else self.window)
        self.window = []
        return out
