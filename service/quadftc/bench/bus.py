"""Lock-step transport benchmark: the FMU plant node in a child process, the controller's loops in
this one, over Zenoh on TCP loopback.

    quadftc bench bus [--json FILE] [--quick]

Per step: the plant's "delay" (state out -> command in: the Zenoh round trip plus the controller's
compute), the controller's "period" (state to state: the whole lock-step cycle), the controller's
compute times, and the speed factor sim time / wall time. Two controllers: a constant hover
command, which measures the protocol alone, and the paper's dual-rate controller, which is what a
run pays. Pinned: both processes on one CPU (quadftc.bus.affinity says why that matters).
Secured: the bus as a run has it (the plant authenticates with a password of the run, the
controller's session runs Zenoh access control), against the same hover run on an open bus.
"""

from __future__ import annotations

import multiprocessing as mp
import multiprocessing.connection as mp_connection
import os
import threading
import time
from contextlib import nullcontext
from dataclasses import replace
from multiprocessing.process import BaseProcess

import numpy as np

from quadftc.bus.affinity import default_cpu, pinned
from quadftc.bus.ctrl_node import ControllerRun, wait_for_plant
from quadftc.bus.messages import RunRequest
from quadftc.bus.plant_node import serve_plant
from quadftc.bus.security import plant_acl, run_secrets
from quadftc.bus.session import BusConfig, loopback_endpoint, loopback_peer, open_session
from quadftc.params import QuadrotorParams
from quadftc.plant.build import default_fmu
from quadftc.plant.fmu_factory import FmuFactory
from quadftc.sim.binding import build_controller, make_reference
from quadftc.sim.core import initial_state
from quadftc.sim.presets import preset

PLANT = "bench"
SCENARIO = "paper-nominal"


class HoverLoops:
    """Constant hover thrust on every rotor (m g / 4 of QuadrotorParams): the loops cost nothing, so
    what is measured is the protocol. The outer samples on the wire are the real controller's first
    one, restamped for each outer step."""

    def __init__(self, outer_sample):
        self._sample = outer_sample
        self._rotors = np.full(4, QuadrotorParams().hover_thrust / 4.0)

    def outer(self, k, t, p, v):
        return replace(self._sample, k=k, t=t)

    def inner(self, k, q, omega, outer):
        return self._rotors


class ControllerLoops:
    """The paper's dual-rate controller, called as the Zenoh engine calls it."""

    def __init__(self, controller):
        self._controller = controller

    def outer(self, k, t, p, v):
        return self._controller.outer.step(k, p, v)

    def inner(self, k, q, omega, outer):
        return self._controller.inner.step(k, q, omega, outer)


def _loops(kind: str, spec):
    cfg = spec.controller_config
    controller = build_controller(cfg, make_reference(spec.reference))
    if kind == "controller":
        return ControllerLoops(controller), cfg
    i = initial_state(spec)
    sample = controller.outer.step(0, i.p, i.v)
    return HoverLoops(sample), cfg


def lockstep(
    n_steps: int, loops: str = "hover", pin: bool = False, timeout: float = 60.0, secured: bool = False
) -> dict:
    """One run of `n_steps` steps of the paper scenario's set-up with `loops` ("hover" or
    "controller") against the built-in FMU served by a plant node in a spawned process; with
    `secured`, on a bus set up as a run's (quadftc.bus.embedded)."""
    spec = preset(SCENARIO)
    ctl, cfg = _loops(loops, spec)
    fmu = default_fmu()
    endpoint = loopback_endpoint()
    request = RunRequest(
        run_id=f"bench{os.getpid()}", dt=cfg.dt, n_steps=n_steps, initial=initial_state(spec), start_timeout_s=timeout
    )
    with (
        run_secrets() if secured else nullcontext() as secrets,
        pinned(default_cpu() if pin else None),  # the child inherits the affinity it is started with
    ):
        listener = BusConfig(listen=(endpoint,))
        plant_cfg = loopback_peer(endpoint)
        if secrets is not None:
            acl = plant_acl([secrets.plant.user], run_id=request.run_id, plant=PLANT)
            listener = replace(listener, auth=secrets.listener(), access_control=acl)
            plant_cfg = loopback_peer(endpoint, auth=secrets.plant_side())
        child = mp.get_context("spawn").Process(
            target=serve_plant, args=(plant_cfg, PLANT, FmuFactory(fmu), 1, timeout), daemon=True
        )
        try:
            outcome, wall, final = _fly_against(child, listener, request, ctl, cfg.N, timeout)
            child.join(timeout)
        finally:
            if child.is_alive():
                child.kill()
                child.join()
    if outcome.reason:
        raise RuntimeError(f"bench run failed: {outcome.reason}")
    plant = dict(final.stats) if final is not None else {}
    return {
        "n_steps": n_steps,
        "loops": loops,
        "pinned": pin,
        "secured": secured,
        "wall_s": wall,
        "per_step_us": wall / n_steps * 1e6,
        "speed_factor": n_steps * request.dt / wall,
        "delay": plant.get("delay"),
        "plant_step": plant.get("step"),
        "period": outcome.stats["period"],
        "inner": outcome.stats["inner"],
        "outer": outcome.stats["outer"],
    }


def _fly_against(child: BaseProcess, listener: BusConfig, request: RunRequest, ctl, n_inner: int, timeout: float):
    """Start the plant process on a session opened with `listener`, fly the run against it;
    returns (outcome, wall time of the run [s], the plant's final message or None)."""
    with open_session(listener) as session:
        child.start()
        if not wait_for_plant(session, PLANT, timeout, also=_exited(child, timeout)):
            raise RuntimeError(f"the plant process did not come up (exit code {child.exitcode})")
        run = ControllerRun(session, request, ctl.inner, n_inner, outer=ctl.outer, plant=PLANT)
        try:
            run.start(timeout)
            t0 = time.perf_counter()
            outcome = run.run()
            wall = time.perf_counter() - t0
            final = run.wait_plant_final(5.0)
        finally:
            run.close()
    return outcome, wall, final


def _exited(child: BaseProcess, timeout: float) -> threading.Event:
    """An event set when `child` exits within `timeout`: a child that dies early ends the wait for its plant."""
    came_up = threading.Event()

    def came_up_on_exit() -> None:
        if mp_connection.wait([child.sentinel], timeout):
            came_up.set()

    threading.Thread(target=came_up_on_exit, daemon=True).start()
    return came_up


VARIANTS = {  # name: (loops, pinned, secured)
    "hover_pinned": ("hover", True, False),
    "hover_pinned_secured": ("hover", True, True),
    "hover_unpinned": ("hover", False, False),
    "controller_pinned": ("controller", True, False),
}


def run(quick: bool = False) -> dict:
    """Every variant; 5 s of flight with --quick, the scenario's 30 s otherwise."""
    spec = preset(SCENARIO)
    dt = spec.controller_config.dt
    seconds = 5.0 if quick else spec.duration_s
    n_steps = int(round(seconds / dt))
    out: dict[str, object] = {"what": "lock-step over Zenoh, FMU plant node in its own process", "scenario": spec.name}
    for name, (loops, pin, secured) in VARIANTS.items():
        out[name] = lockstep(n_steps, loops, pin, secured=secured)
    open_, secured_ = out["hover_pinned"], out["hover_pinned_secured"]
    assert isinstance(open_, dict) and isinstance(secured_, dict)
    out["secured_over_open"] = {  # > 1: the secured bus takes longer per lock-step cycle
        stat: secured_["period"][stat] / open_["period"][stat] for stat in ("median_us", "p99_us")
    }
    return out


def summary_lines(res: dict) -> list[str]:
    lines = [f"bus: {res['what']} ({res['scenario']})"]
    for name in VARIANTS:
        r = res[name]
        delay, period = r["delay"] or {}, r["period"]
        lines.append(
            f"  {name:18s} {r['speed_factor']:7.1f}x real time, period median {period['median_us']:.0f} us "
            f"p99 {period['p99_us']:.0f} us, delay median {delay.get('median_us', float('nan')):.0f} us"
        )
    ratio = res.get("secured_over_open")
    if ratio:
        lines.append(
            f"  secured / open period: median {ratio['median_us']:.3f}, p99 {ratio['p99_us']:.3f} (hover, pinned)"
        )
    return lines
