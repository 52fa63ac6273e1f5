"""Lock-step benchmark: the toy plant in a child process, the controller here, TCP loopback.

    python -m service.bus.bench [--steps 1500] [--controller null|toy] [--same-cpu] [--json FILE]

Reports, per step: the plant's "delay" (state out -> command in, i.e. the Zenoh round trip plus
the controller's compute), the controller's "period" (state to state, the whole lock-step
cycle), the controller's compute time, and the speed factor sim time / wall time.
`--same-cpu` pins both processes to one CPU: in a small VM a cross-CPU wake-up costs tens of
microseconds, and a lock-step has only one side busy at a time.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import multiprocessing.connection as mp_connection
import os
import sys
import threading
import time

import numpy as np

from quadftc.bus.ctrl_node import ControllerRun, wait_for_plant
from quadftc.bus.messages import OuterSample, RunRequest, SolveStats
from quadftc.bus.session import BusConfig, loopback_endpoint, open_session
from quadftc.bus.toy import N_DEFAULT, ToyController, serve_toy_plant
from quadftc.params import INNER_PERIOD_S, QuadrotorParams


class NullController:
    """Constant hover command: measures the protocol, not a controller."""

    def __init__(self, hover_n: float = QuadrotorParams().hover_thrust / 4):
        self._rotors = np.full(4, hover_n)
        self._stats = SolveStats(success=True)

    def outer(self, k, t, p, v) -> OuterSample:
        return OuterSample(
            k=k,
            t=t,
            q_r=np.zeros(3),
            u_T=4 * self._rotors[0],
            sigma_p=1.0,
            sigma_p0=np.zeros(3),
            s_p=np.zeros(3),
            stats=self._stats,
        )

    def inner(self, k, q, omega, outer):
        return self._rotors


def lockstep_bench(
    n_steps: int = 1500, controller: str = "null", same_cpu: bool = False, timeout: float = 60.0
) -> dict:
    ep = loopback_endpoint()
    cpu = min(os.sched_getaffinity(0)) if same_cpu else None
    if cpu is not None:
        os.sched_setaffinity(0, {cpu})
    ctx = mp.get_context("spawn")
    wake = threading.Event()
    child = ctx.Process(target=serve_toy_plant, args=(BusConfig(connect=(ep,)), "bench", 1, cpu), daemon=True)
    try:
        with open_session(BusConfig(listen=(ep,))) as session:
            child.start()
            # wait for the plant's token, or for the child to die (its sentinel), whichever first
            threading.Thread(
                target=lambda: mp_connection.wait([child.sentinel], timeout) and wake.set(), daemon=True
            ).start()
            if not wait_for_plant(session, "bench", timeout, also=wake):
                raise RuntimeError(f"the plant process did not come up (exit code {child.exitcode})")
            ctl = NullController() if controller == "null" else ToyController()
            request = RunRequest(run_id=f"bench{os.getpid()}", dt=INNER_PERIOD_S, n_steps=n_steps)
            run = ControllerRun(session, request, ctl.inner, N_DEFAULT, outer=ctl.outer, plant="bench")
            try:
                run.start()
                t0 = time.perf_counter()
                outcome = run.run()
                wall = time.perf_counter() - t0
                final = run.wait_plant_final(5.0)
            finally:
                run.close()
        child.join(timeout)
    finally:
        if child.is_alive():
            child.kill()
            child.join()
        if cpu is not None:
            os.sched_setaffinity(0, set(range(os.cpu_count() or 1)))
    if outcome.reason:
        raise RuntimeError(f"bench run failed: {outcome.reason}")
    plant = dict(final.stats) if final is not None else {}
    return {
        "n_steps": n_steps,
        "controller": controller,
        "same_cpu": same_cpu,
        "wall_s": wall,
        "per_step_us": wall / n_steps * 1e6,
        "speed_factor": n_steps * request.dt / wall,
        "delay": plant.get("delay"),
        "plant_step": plant.get("step"),
        "period": outcome.stats["period"],
        "inner": outcome.stats["inner"],
        "outer": outcome.stats["outer"],
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=1500)
    ap.add_argument("--controller", choices=["null", "toy"], default="null")
    ap.add_argument("--same-cpu", action="store_true")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    result = lockstep_bench(args.steps, args.controller, args.same_cpu)
    text = json.dumps(result, indent=2)
    print(text)
    if args.json:
        with open(args.json, "w") as fh:
            fh.write(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
