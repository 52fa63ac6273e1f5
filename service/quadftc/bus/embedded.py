"""The embedded default: plant node and controller on this machine, one Zenoh peer session each on
loopback (explicit tcp endpoint on a free port, multicast scouting off, no router).

Each run has its own secret: a fresh password for its plant's user, handed to the plant node (as
an argument, never on a command line or in the environment) and in a 0600 dictionary file that
exists for the run. The controller's session accepts only that user, and its access control lets
the plant put nothing but what a plant of this run puts (quadftc.bus.security.plant_acl): another
session on the machine can neither join the run nor forge its faults or commands.

    outcome = fly_embedded(request, factory, inner, N, outer=outer)

The plant node runs in a thread of this process on the controller's own session, or with
separate_process=True in a process of its own (a fork of a server that has imported the plant's
modules; `factory` must then be picklable: a module-level function or
quadftc.plant.fmu_factory.FmuFactory). In a thread, every command, state, status and liveliness
token is still a Zenoh sample on the run's key expressions through the same codec; Zenoh hands it
to the subscriber inside the session, without a socket. That is what a plant in the same process
is to Zenoh, and it is most of the cost of a lock-step step gone (a batch of flights in worker
processes flies this way); a session that listens on nothing also has nothing to secure. A plant
process is a peer on loopback with the run's secret, as above. The Zenoh engine
(quadftc.engine.zenoh) flies its runs through here; with remote endpoints, use ControllerRun on a
session of your own BusConfig instead.
"""

from __future__ import annotations

import multiprocessing as mp
import multiprocessing.connection as mp_connection
import os
import shutil
import signal
import sys
import tempfile
import threading
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager, contextmanager
from dataclasses import replace
from multiprocessing.context import ForkServerProcess
from typing import Any

import zenoh

from quadftc.bus.ctrl_node import ControllerRun, OuterNode, RunOutcome, wait_for_plant
from quadftc.bus.lockstep import FaultsAt, InnerFn, OuterFn, PlantFactory, PlantRefused, PlantUnavailable
from quadftc.bus.messages import Event, Phase, RunRequest
from quadftc.bus.plant_node import PlantNode, serve_plant
from quadftc.bus.security import plant_acl, run_secrets
from quadftc.bus.session import BusConfig, loopback_endpoint, loopback_peer, open_session
from quadftc.plant.interface import PlantState


def fly_embedded(
    request: RunRequest,
    factory: PlantFactory,
    inner: InnerFn,
    N: int,
    outer: OuterFn | None = None,
    faults_at: FaultsAt | None = None,
    on_state: Callable[[PlantState], None] | None = None,
    separate_process: bool = False,
    start_timeout_s: float = 30.0,
    outer_participant: OuterFn | None = None,
    keep: bool = True,
    on_plant_event: Callable[[Event], None] | None = None,
    before_state: Callable[[int], None] | None = None,
) -> RunOutcome:
    """Fly one run over Zenoh on loopback and return the controller's outcome (its
    plant_status is the plant's final status when it arrived in time). With `outer_participant`
    (and outer None) the outer loop is a participant of its own (an OuterNode on this session)
    that follows the plant state and publishes the outer samples the inner loop waits for."""
    name = f"embedded-{request.run_id}"
    loops = (inner, N, outer, name, faults_at, on_state, start_timeout_s, outer_participant, keep)
    if not separate_process:
        with open_session(BusConfig()) as session, _embedded_plant(session, None, name, factory, start_timeout_s):
            return fly_on_session(session, request, *loops, on_plant_event, before_state)
    endpoint = loopback_endpoint()
    with run_secrets() as secrets:
        listener = BusConfig(
            listen=(endpoint,),
            auth=secrets.listener(),
            access_control=plant_acl([secrets.plant.user], run_id=request.run_id, plant=name),
        )
        plant_cfg = loopback_peer(endpoint, auth=secrets.plant_side())
        with (
            open_session(listener) as session,
            _embedded_plant(session, plant_cfg, name, factory, start_timeout_s) as child,
        ):
            # the same run on this session, against the plant just started: every argument passes through
            outcome = fly_on_session(session, request, *loops, on_plant_event, before_state)
            return _with_ending(outcome, child)


def _with_ending(outcome: RunOutcome, child: _PlantProcess | None) -> RunOutcome:
    """A run that failed because its plant process ended (a crash in the FMU's native code, a
    kill) says so, with the exit code or signal, rather than only that the plant was lost."""
    if outcome.phase is Phase.done or child is None:
        return outcome
    child.process.join(1.0)  # it is gone, or going: its token went with its session
    code = child.process.exitcode
    if code is None or code == 0:  # alive, or it ended as it should after its run
        return outcome
    return replace(outcome, reason=f"the plant process ended while the run flew ({child.ending()})")


@contextmanager
def _embedded_plant(
    session: zenoh.Session,
    plant_cfg: BusConfig | None,
    name: str,
    factory: PlantFactory,
    start_timeout_s: float,
) -> Iterator[_PlantProcess | None]:
    """The plant node `name` in a process of its own on `plant_cfg` (None: in a thread of this
    one, on `session`), seen from `session` before the body runs and gone after it; its process."""
    ready = threading.Event()  # set early when a plant process dies before it is seen
    plant: AbstractContextManager[_PlantProcess | None] = (
        _plant_thread(session, name, factory)
        if plant_cfg is None
        else _plant_process(plant_cfg, name, factory, ready, start_timeout_s)
    )
    with plant as child:
        if not wait_for_plant(session, name, start_timeout_s, also=ready):
            if child is not None and ready.is_set():
                child.process.join(1.0)  # its pipe closed as it ended: reap it for its exit code
            if child is None or child.process.exitcode is None:
                raise PlantUnavailable(f"the plant did not come up within {start_timeout_s} s")
            raise PlantUnavailable(f"the plant process ended before it came up ({child.ending()})")
        try:
            yield child
        except PlantRefused as exc:  # the embedded node's name and the run id mean nothing to a user
            raise PlantUnavailable(f"the plant could not start: {exc.reason.removeprefix('plant_error: ')}") from None


@contextmanager
def _plant_thread(session: zenoh.Session, name: str, factory: PlantFactory) -> Iterator[None]:
    """A PlantNode in a thread of this process, on the controller's session."""
    node = PlantNode(session, name, factory).start()
    try:
        yield None
    finally:
        node.close()


def exit_description(code: int | None) -> str:
    """A process's end as a user reads it: "killed by SIGSEGV", "exit code 1"."""
    return f"killed by {signal.Signals(-code).name}" if code is not None and code < 0 else f"exit code {code}"


def plant_scratch() -> str:
    """A fresh folder for a plant's process to keep its temporary files in (the FMU it unpacks);
    whoever started the process removes it once the process has ended, however it ended."""
    return tempfile.mkdtemp(prefix="quadftc-plant-")


class _PlantProcess:
    """A spawned plant process and the pipe on which it reports the error that ended it."""

    def __init__(self, process: ForkServerProcess, errors: mp_connection.Connection):
        self.process, self.errors = process, errors

    def ending(self) -> str:
        """How it ended, in its own words when it could still say (an exception), else its exit."""
        how = exit_description(self.process.exitcode)
        try:
            said = self.errors.recv() if self.errors.poll() else None
        except (EOFError, OSError):
            said = None
        return f"{how}: {said}" if said else how


def _serve_plant_reporting(errors: mp_connection.Connection, scratch: str, *args: Any) -> None:
    """serve_plant in the child, its temporary files (the FMU it unpacks) in `scratch`; an exception
    that ends it is sent to the parent before it exits. Once it has served, the child ends at once:
    its session and its FMU are closed by then, and the interpreter's teardown (module finalisers of
    Zenoh, fmpy, CasADi) took most of a second that a stopped run's answer waited for."""
    tempfile.tempdir = scratch
    try:
        serve_plant(*args)
    except BaseException as exc:
        errors.send(f"{type(exc).__name__}: {exc}")
        raise
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)


# What a plant process imports to serve a run: its fork server imports them once, and each plant
# process is a fork of it. A fresh interpreter per run (spawn) took 0.4 s of CPU at every start,
# and twenty runs started together made the runs already flying late. The server itself starts
# as a spawned interpreter does, on the first plant process; it holds no thread or session. A
# process has one fork server: what else forks from it adds its modules (preload_in_fork_server)
# when it is imported, before the server starts.
_PRELOAD = ["quadftc.bus.embedded", "quadftc.plant.fmu_factory", "quadftc.plant.runner"]


def preload_in_fork_server(*modules: str) -> None:
    """Have the fork server import `modules` too (no effect once it has started)."""
    _PRELOAD.extend(m for m in modules if m not in _PRELOAD)


def fork_server_context() -> mp.context.ForkServerContext:
    """The multiprocessing context whose processes are forks of the preloaded server."""
    ctx = mp.get_context("forkserver")
    # read when the server starts, once; the last one freezes what the others made
    ctx.set_forkserver_preload([*_PRELOAD, "quadftc.bus.fork_frozen"])
    return ctx


def _same_cpus(pid: int | None) -> None:
    """A fork server's child has the server's CPUs: give it this process's, which a batch run may
    have pinned (quadftc.bus.affinity) before it asked for the plant."""
    if pid is not None and hasattr(os, "sched_setaffinity"):
        try:
            os.sched_setaffinity(pid, os.sched_getaffinity(0))
        except OSError:  # it ended already: its sentinel says so
            pass


@contextmanager
def _plant_process(
    plant_cfg: BusConfig, name: str, factory: PlantFactory, ready: threading.Event, start_timeout_s: float
) -> Iterator[_PlantProcess]:
    """A plant node serving one run in a fresh interpreter; `ready` is set if it exits within
    start_timeout_s, so a child that dies early ends the wait for its plant."""
    ctx = fork_server_context()
    receive, send = ctx.Pipe(duplex=False)
    # the child's temporary folder, removed here once it has ended: a plant that crashes leaves
    # no unpacked copy of its FMU behind
    scratch = plant_scratch()
    child = ctx.Process(target=_serve_plant_reporting, args=(send, scratch, plant_cfg, name, factory, 1), daemon=True)
    try:
        child.start()
        _same_cpus(child.pid)
        send.close()  # the child holds the sending end now
        sentinel = child.sentinel

        def ready_on_exit() -> None:
            if mp_connection.wait([sentinel], start_timeout_s):
                ready.set()

        threading.Thread(target=ready_on_exit, daemon=True).start()
        yield _PlantProcess(child, receive)
    finally:
        child.join(5.0)
        if child.is_alive():
            child.kill()
            child.join()
        receive.close()
        shutil.rmtree(scratch, ignore_errors=True)


def fly_on_session(
    session: zenoh.Session,
    request: RunRequest,
    inner: InnerFn,
    N: int,
    outer: OuterFn | None,
    plant: str,
    faults_at: FaultsAt | None = None,
    on_state: Callable[[PlantState], None] | None = None,
    start_timeout_s: float = 30.0,
    outer_participant: OuterFn | None = None,
    keep: bool = True,
    on_plant_event: Callable[[Event], None] | None = None,
    before_state: Callable[[int], None] | None = None,
) -> RunOutcome:
    """Fly one run on an open session against the plant node `plant` (already seen): the
    controller (and, with `outer_participant`, an outer-loop participant beside it)."""
    participant: tuple[OuterNode, threading.Thread] | None = None
    if outer_participant is not None:
        if outer is not None:
            raise ValueError("give the outer loop inline (outer) or as a participant (outer_participant), not both")
        node = OuterNode(session, request.run_id, request.n_steps, outer_participant, N, plant=plant)
        participant = node, threading.Thread(target=node.run, name=f"quadftc-outer-{request.run_id}", daemon=True)
    run = ControllerRun(
        session,
        request,
        inner,
        N,
        outer=outer,
        plant=plant,
        faults_at=faults_at,
        on_state=on_state,
        keep=keep,
        on_plant_event=on_plant_event,
        before_state=before_state,
    )
    try:
        if participant is not None:
            participant[1].start()
        run.start(start_timeout_s)
        outcome = run.run()
        final = run.wait_plant_final(2.0)
        return replace(outcome, plant_status=final) if final is not None else outcome
    finally:
        run.close()
        if participant is not None:
            node, thread = participant
            node.stop()
            thread.join(5.0)
            node.close()
