"""Deliberate faults of the link into a plant node, to test that the rest of the protocol tolerates
them: `ChaosConfig` says how much, `ChaosInbox` applies it to the plant's command inbox."""

from __future__ import annotations

import math
import random
import time
from collections import deque
from dataclasses import dataclass
from typing import TYPE_CHECKING

from quadftc.bus.inbox import Inbox

if TYPE_CHECKING:
    import zenoh

    from quadftc.bus.plant_node import PlantRunStats


@dataclass(frozen=True)
class ChaosConfig:
    """Deliberate faults of the link into the plant, to test that the rest tolerates them: each
    rotor command received is dropped with probability `drop`, and the others are delivered
    `delay_ms` late, from a seeded RNG (the same seed drops the same commands). What follows is the
    protocol's own behaviour: in real time a command missing at its deadline is replaced by the
    last one (sample-and-hold, counted in held_steps); in lock-step a delay only slows the flight
    (the samples stay bit for bit the same), and a dropped command stalls it until the watchdog."""

    drop: float = 0.0
    delay_ms: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        if not (0.0 <= self.drop <= 1.0):
            raise ValueError(f"chaos drop must be a probability in [0, 1], got {self.drop!r}")
        if not (math.isfinite(self.delay_ms) and self.delay_ms >= 0.0):
            raise ValueError(f"chaos delay_ms must be >= 0, got {self.delay_ms!r}")

    @property
    def active(self) -> bool:
        return self.drop > 0.0 or self.delay_ms > 0.0


class ChaosInbox:
    """The command inbox as seen through a ChaosConfig: recv(deadline) and poll() like Inbox."""

    def __init__(self, inbox: Inbox, chaos: ChaosConfig, stats: PlantRunStats):
        self.inbox, self.chaos, self.stats = inbox, chaos, stats
        self._rng = random.Random(chaos.seed)
        self._delayed: deque[tuple[float, zenoh.Sample]] = deque()  # (release time, sample), in arrival order

    def _admit(self, sample: zenoh.Sample) -> None:
        if self._rng.random() < self.chaos.drop:
            self.stats.chaos_dropped += 1
            return
        self.stats.chaos_delayed += self.chaos.delay_ms > 0.0
        self._delayed.append((time.monotonic() + self.chaos.delay_ms / 1e3, sample))

    def _ready(self) -> zenoh.Sample | None:
        if self._delayed and self._delayed[0][0] <= time.monotonic():
            return self._delayed.popleft()[1]
        return None

    def poll(self) -> zenoh.Sample | None:
        while (sample := self.inbox.poll()) is not None:
            self._admit(sample)
        return self._ready()

    def recv(self, deadline: float) -> zenoh.Sample | None:
        while True:
            ready = self.poll()
            if ready is not None:
                return ready
            wake = deadline if not self._delayed else min(deadline, self._delayed[0][0])
            sample = self.inbox.recv(wake)
            if sample is not None:
                self._admit(sample)
            elif self.inbox.interrupted or time.monotonic() >= deadline:
                return self._ready()

    def interrupt(self) -> None:
        self.inbox.interrupt()

    def close(self) -> None:
        self.inbox.close()
