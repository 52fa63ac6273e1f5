"""The embedded default: plant node and controller on this machine, one Zenoh peer session each on
loopback (explicit tcp endpoint on a free port, multicast scouting off, no router).

    outcome = fly_embedded(request, factory, inner, N, outer=outer)

The plant node runs in a thread of this process, or with separate_process=True in a fresh
interpreter (multiprocessing spawn; `factory` must then be picklable: a module-level function or
an FmuFactory). This is what `quadftc run --transport zenoh` can call; with remote endpoints, use
ControllerRun on a session of your own BusConfig instead.
"""

from __future__ import annotations

import multiprocessing as mp
import multiprocessing.connection as mp_connection
import threading
from dataclasses import replace
from typing import Callable

from service.bus.ctrl_node import ControllerRun, RunOutcome, wait_for_plant
from service.bus.lockstep import FaultsAt, InnerFn, OuterFn, PlantFactory, PlantUnavailable
from service.bus.messages import RunRequest
from service.bus.plant_node import PlantNode, serve_plant
from service.bus.session import BusConfig, loopback_endpoint, loopback_peer, open_session
from service.plant.interface import PlantState


def fly_embedded(request: RunRequest, factory: PlantFactory, inner: InnerFn, N: int, outer: OuterFn | None = None,
                 faults_at: FaultsAt | None = None, on_state: Callable[[PlantState], None] | None = None,
                 separate_process: bool = False, start_timeout_s: float = 30.0) -> RunOutcome:
    """Fly one run over Zenoh on loopback and return the controller's outcome (its
    plant_status is the plant's final status when it arrived in time)."""
    endpoint = loopback_endpoint()
    name = f"embedded-{request.run_id}"
    with open_session(BusConfig(listen=(endpoint,))) as session:
        node = plant_session = child = None
        ready = threading.Event()
        try:
            if separate_process:
                child = mp.get_context("spawn").Process(
                    target=serve_plant, args=(loopback_peer(endpoint), name, factory, 1), daemon=True)
                child.start()
                threading.Thread(target=lambda: mp_connection.wait([child.sentinel], start_timeout_s) and ready.set(),
                                 daemon=True).start()
            else:
                plant_session = open_session(loopback_peer(endpoint))
                node = PlantNode(plant_session, name, factory).start()
            if not wait_for_plant(session, name, start_timeout_s, also=ready):
                raise PlantUnavailable(f"the embedded plant node did not come up within {start_timeout_s} s"
                                       + (f" (exit code {child.exitcode})" if child is not None else ""))
            run = ControllerRun(session, request, inner, N, outer=outer, plant=name, faults_at=faults_at,
                                on_state=on_state)
            try:
                run.start(start_timeout_s)
                outcome = run.run()
                final = run.wait_plant_final(2.0)
                if final is not None:
                    outcome = replace(outcome, plant_status=final)
            finally:
                run.close()
            return outcome
        finally:
            if node is not None:
                node.close()
                plant_session.close()
            if child is not None:
                child.join(5.0)
                if child.is_alive():
                    child.kill()
                    child.join()
