"""Child process of test_solver_faults: the paper's fault flown with IPOPT alone, then by three
runs at once in threads of this process (as the service flies runs); prints the columns that
differ from the solo flight. A crash of the process is what the test looks for first."""

from __future__ import annotations

import json
import sys
import threading

import numpy as np

from quadftc.engine.inprocess import InProcessRun
from quadftc.sim.presets import preset
from quadftc.sim.scenario import ScenarioSpec
from quadftc.sim.telemetry import COLUMNS


def main(n_threads: int, duration_s: float) -> int:
    data = preset("paper-fault").model_dump()
    data["controller"]["solver"] = "ipopt"
    data["duration_s"] = duration_s
    data["faults"] = [dict(f, at_s=min(f["at_s"], duration_s / 2)) for f in data["faults"]]
    spec = ScenarioSpec.model_validate(data)
    solo = InProcessRun(spec)
    solo.run()
    ref = solo.telemetry.data[: solo.telemetry.n].copy()
    flown: dict[int, np.ndarray] = {}

    def fly(i: int) -> None:
        run = InProcessRun(spec)
        run.run()
        flown[i] = run.telemetry.data[: run.telemetry.n].copy()

    threads = [threading.Thread(target=fly, args=(i,)) for i in range(n_threads)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    differ = sorted(
        {
            c
            for out in flown.values()
            for j, c in enumerate(COLUMNS)
            if out.shape != ref.shape or not np.array_equal(out[:, j], ref[:, j], equal_nan=True)
        }
    )
    print(json.dumps({"runs": len(flown), "steps": int(ref.shape[0]), "differ": differ}))
    return 0


if __name__ == "__main__":
    sys.exit(main(int(sys.argv[1]), float(sys.argv[2])))
