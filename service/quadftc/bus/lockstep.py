"""The lock-step co-simulation protocol over Zenoh, and what both sides share.

The plant side is service.bus.plant_node (PlantRun, PlantNode), the controller side
service.bus.ctrl_node (ControllerRun, OuterNode). Both are written against small protocols
(SteppablePlant here; outer/inner callables) so that any plant (the FMU runner, a toy model) and
any controller can be plugged in.

Starting a run (the run request)
--------------------------------
A plant node holds the liveliness token `quadftc/@v1/plants/<name>` while it is available and
declares the queryable `quadftc/@v1/plants/<name>/start`. A controller

1. declares its subscribers for the run (state, status; outer samples when the outer loop is a
   separate participant) and a liveliness subscriber on the plant's token;
2. sends a Zenoh query to `.../start` whose payload is a JSON run request
   (`codec.encode_run_request`, encoding application/json;quadftc.run-request.v1):

       {"schema": "quadftc.run-request", "version": 1, "run_id": "r42", "dt": 0.02, "n_steps": 1500,
        "initial": {"p": [0,0,0], "v": [0,0,0], "q": [0,0,0], "omega": [0,0,0]},
        "speed": null, "realtime": false, "watchdog_s": 1.0, "safety": "hover",
        "faults": [{"at_k": 750, "faults": {...}}], "status_every": 50, "start_timeout_s": 5.0}

3. the plant validates it, creates the plant (`dt`, `initial`), declares its own subscribers
   (command, fault) and replies with a run reply
   `{"schema": "quadftc.run-reply", "version": 1, "run_id": ..., "accepted": true, "plant": name,
   "reason": ""}`; a refusal ("busy", "bad_request: ...", "plant_error: ...") is the same object
   with accepted false, sent as a Zenoh error reply;
4. the plant waits (event-driven, up to start_timeout_s) until its state publisher has a
   subscriber, then publishes state k = 0 and the lock-step starts.

Because the controller declared its subscribers before it sent the query, and a reply travels
after the declarations on the same links, state 0 cannot be missed.

Lock-step
---------
For k = 0 .. n_steps - 1: the plant publishes state k; the controller runs its outer loop when
k % N == 0 (publishing the outer sample), otherwise holds the last outer sample, runs its inner
loop and publishes the rotor command for k; the plant applies the fault commands due at k,
integrates over [k dt, (k+1) dt) with that command and publishes state k + 1. The last state has
k = n_steps and gets no command. When the outer loop is a separate participant (OuterNode), the
inner loop waits at every outer instant for that instant's outer sample.

Without `realtime` the plant always waits for the command of step k, so pacing (speed None = as
fast as possible, or s x real time) cannot change the flight: the samples are those of the
in-process loop, bit for bit (float64 on the wire, same operations in the same order).

With `realtime` the plant keeps a wall clock (step k is due at t0 + k dt / speed); a command that
is not there by the due time of step k + 1 is replaced by the last one received (sample-and-hold)
and counted. Computation delay (state out -> command in), loop jitter (actual - due publish time)
and the counts are published on `.../status` every status_every steps and at the end.

Watchdog: no command for watchdog_s (wall) -> the safety policy: "hold" the last command, "hover"
(m g / 4 per rotor), or "stop" the run as failed; recorded as a "watchdog" event. A command for the
current step after that resumes control ("watchdog_recovered").

Plant lost: the controller ends the run as failed (telemetry kept) when the plant's liveliness
token disappears (immediate when the plant process dies: its TCP link closes), when the plant
reports a failed status, or when no state arrives for state_timeout_s.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol, runtime_checkable

import numpy as np
import zenoh

from quadftc.bus import codec
from quadftc.bus.codec import CodecError, Reject, RejectCounter
from quadftc.bus.messages import Estimates, OuterSample, RotorCommand, RunRequest
from quadftc.bus.session import summarize_us
from quadftc.plant.interface import Faults, PlantState

BLOCK = zenoh.CongestionControl.BLOCK  # lock-step samples must never be dropped


@runtime_checkable
class SteppablePlant(Protocol):
    """What the plant side needs of a plant (service.plant.runner.FmuPlant has it)."""

    @property
    def k(self) -> int: ...

    def state(self) -> PlantState: ...

    def step(self, rotor_cmd: np.ndarray) -> PlantState: ...

    def set_faults(self, faults: Faults) -> None: ...


PlantFactory = Callable[[RunRequest], SteppablePlant]
OuterFn = Callable[[int, float, np.ndarray, np.ndarray], OuterSample]  # (k, t, p, v) -> outer sample
# (k, q, omega, outer sample) -> RotorCommand | rotors (4,) | (RotorCommand | rotors, Estimates | None)
InnerFn = Callable[[int, np.ndarray, np.ndarray, OuterSample], object]
FaultsAt = Callable[[int], Faults]


def enc(what: codec.Schema | str) -> zenoh.Encoding:
    """The Zenoh encoding of a binary schema (codec.Schema) or of a JSON message ("fault", ...)."""
    return zenoh.Encoding(codec.ENCODING[what] if isinstance(what, codec.Schema) else codec.JSON_ENCODING[what])


class PlantUnavailable(RuntimeError):
    """No plant node answered, or it refused the run request."""


def split_inner(result, k: int, t: float) -> tuple[RotorCommand, Estimates | None]:
    """The command (and estimates) in what an inner loop returned: a RotorCommand, rotor thrusts
    (4,), any object with a `rotors` attribute (e.g. service.control's inner sample), or a tuple
    (one of those, Estimates | None)."""
    est = None
    if isinstance(result, tuple):
        result, est = result
    if isinstance(result, RotorCommand):
        if result.k != k:
            raise ValueError(f"inner loop returned a command for k={result.k} at step {k}")
        return result, est
    rotors = getattr(result, "rotors", result)
    return RotorCommand(k=k, t=t, rotors=rotors), est


def decode_sample(sample: zenoh.Sample, decode, rejects: RejectCounter):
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

    def __init__(self):
        self.window: list[float] = []
        self.all: list[float] = []

    def add(self, us: float) -> None:
        self.window.append(us)
        self.all.append(us)

    def report(self, whole: bool) -> dict:
        out = summarize_us(self.all if whole else self.window)
        self.window = []
        return out
