"""One FMU instance reused across runs: what a plant node serving an FMU builds each run's plant with."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Protocol

from quadftc.plant.interface import InitialState

if TYPE_CHECKING:
    from quadftc.plant.runner import FmuPlant


class PlantRequest(Protocol):
    """What the factory reads of a run request (quadftc.bus.messages.RunRequest, a layer above)."""

    @property
    def dt(self) -> float: ...

    @property
    def initial(self) -> InitialState: ...


class FmuFactory:
    """A plant node's PlantFactory (quadftc.bus.lockstep) over quadftc.plant.runner.FmuPlant: it
    keeps one FMU instance and resets it for each run (a new instance only when dt changes).

    Called with a run request, of which it reads `dt` and `initial`; `open(dt, initial)` takes them
    as plain values. Picklable: a spawned plant process gets the paths and loads the FMU itself."""

    def __init__(self, fmu_path: str | Path | None = None, mapping: str | Path | None = None):
        self.fmu_path, self.mapping = fmu_path, mapping
        self._plant: FmuPlant | None = None

    def __call__(self, request: PlantRequest) -> FmuPlant:
        return self.open(request.dt, request.initial)

    def open(self, dt: float, initial: InitialState) -> FmuPlant:
        # fmpy loads here, in the process that flies the FMU: a caller that only builds the factory
        # and hands it to a spawned plant process never pays for it.
        from quadftc.plant.runner import FmuPlant

        plant = self._plant
        if plant is not None and not plant.closed and plant.dt == dt:
            plant.reset(initial)
            return plant
        self.close()
        self._plant = FmuPlant(self.fmu_path, mapping=self.mapping, dt=dt, initial=initial)
        return self._plant

    def close(self) -> None:
        if self._plant is not None:
            self._plant.close()
            self._plant = None
