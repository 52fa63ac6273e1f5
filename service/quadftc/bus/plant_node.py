"""The plant side of the lock-step protocol (see quadftc.bus.lockstep), and `quadftc plant`.

PlantNode hosts one plant on the bus: it holds the liveliness token quadftc/@v1/plants/<name>,
answers run requests on quadftc/@v1/plants/<name>/start and flies one PlantRun at a time.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import zenoh

from quadftc.bus import codec, keys
from quadftc.bus import messages as msg
from quadftc.bus.chaos import ChaosConfig, ChaosInbox
from quadftc.bus.codec import CodecError, Reject, RejectCounter
from quadftc.bus.inbox import Inbox, Waker
from quadftc.bus.lockstep import (
    BLOCK,
    PlantFactory,
    SteppablePlant,
    Window,
    decode_sample,
    enc,
)
from quadftc.bus.session import BusConfig, has_subscriber, open_session
from quadftc.params import QuadrotorParams
from quadftc.plant.interface import PlantError, PlantState
from quadftc.types import FloatArray

_log = logging.getLogger(__name__)


@dataclass
class PlantRunStats:
    """Counts and timings of one plant run (mutable accumulator, reported as status JSON)."""

    steps: int = 0
    held_steps: int = 0  # realtime: steps flown on the previous command (late or missing)
    late_arrivals: int = 0  # realtime: commands that came after their step was flown
    safety_steps: int = 0  # steps flown on the watchdog's safety command
    faults_applied: int = 0
    chaos_dropped: int = 0  # commands a ChaosConfig dropped
    chaos_delayed: int = 0  # commands it delivered late
    delay: Window = field(default_factory=Window)  # state out -> command in [us]
    jitter: Window = field(default_factory=Window)  # paced: actual - due publish time [us]
    step: Window = field(default_factory=Window)  # plant.step wall time [us]

    def report(self, whole: bool = False) -> dict[str, object]:
        return {
            "steps": self.steps,
            "held_steps": self.held_steps,
            "late_arrivals": self.late_arrivals,
            "missing": self.held_steps - self.late_arrivals,
            "safety_steps": self.safety_steps,
            "faults_applied": self.faults_applied,
            "chaos_dropped": self.chaos_dropped,
            "chaos_delayed": self.chaos_delayed,
            "delay": self.delay.report(whole),
            "jitter": self.jitter.report(whole),
            "step": self.step.report(whole),
        }


# Paced runs wait on the stop event until this long before a step is due, then sleep the rest in
# one timed sleep: time.sleep is an absolute CLOCK_MONOTONIC sleep (clock_nanosleep) on Linux, so
# it ends within the kernel's timer slack (~50 us) of the due time without holding a core. The
# stop event's own timed wait wakes a little later (it is a condition wait); the rest is a
# millisecond at most, so a stop during it costs no more than that.
FINAL_SLEEP_S = 0.001


class PlantRun:
    """One run on the plant side: the lock-step engine. `run()` blocks until the run ends."""

    def __init__(
        self,
        session: zenoh.Session,
        request: msg.RunRequest,
        plant: SteppablePlant,
        name: str,
        waker: Waker,
        hover_thrust_n: float | None,
        chaos: ChaosConfig | None,
        spin_s: float = 0.0,
    ):
        self.request = request
        self._spin_s = spin_s  # paced: > 0 busy-waits the last spin_s of every step (a baseline only)
        self.plant = plant
        self.name = name
        self.rejects = RejectCounter()
        self.stats = PlantRunStats()
        self.events: list[msg.Event] = []
        self.phase = msg.Phase.starting
        self.reason = ""
        self.detail = ""
        self._params = QuadrotorParams()
        self._hover = hover_thrust_n
        rid = request.run_id
        self._cmd_in: Inbox | ChaosInbox = Inbox(session, keys.cmd(rid), waker)
        if chaos is not None and chaos.active:
            self._cmd_in = ChaosInbox(self._cmd_in, chaos, self.stats)
        self._fault_in = Inbox(session, keys.fault(rid), waker)
        self._state_pub = session.declare_publisher(
            keys.state(rid), encoding=enc(codec.Schema.STATE), congestion_control=BLOCK, express=True
        )
        self._event_pub = session.declare_publisher(keys.events(rid), encoding=enc("event"))
        self._status_pub = session.declare_publisher(keys.status(rid), encoding=enc("status"))
        self._pending: list[msg.FaultCommand] = list(request.faults)
        self._stop = threading.Event()
        self._go = threading.Event()  # a subscriber of the state is there, or stop()
        self._left = threading.Event()  # nobody follows the state any more: the controller is gone
        self._leave_listener: zenoh.MatchingListener[None] | None = None
        self._last: msg.RotorCommand | None = None  # the newest command received (what "hold" holds)
        self._last_cmd_wall = 0.0
        self._tripped = False
        self._t_first = 0.0  # wall time state 0 went out
        self._state: PlantState | None = None  # the last state published
        self._k = 0
        self._t = 0.0

    # -- outputs --------------------------------------------------------------------------------
    def _event(self, kind: str, **detail: object) -> None:
        ev = msg.Event(k=self._k, t=self._t, source="plant", kind=kind, detail=detail)
        self.events.append(ev)
        self._event_pub.put(codec.encode_event(ev))

    def _status(self, whole: bool = False) -> None:
        stats = self.stats.report(whole)
        if self.reason:
            stats["reason"] = self.reason
            stats["detail"] = self.detail  # e.g. the FMU's own message: the controller reports it
        st = msg.Status(
            k=self._k, t=self._t, source="plant", phase=self.phase, stats=stats, rejects=self.rejects.as_dict()
        )
        self._status_pub.put(codec.encode_status(st))

    def _publish(self, state: PlantState) -> float:
        self._state, self._k, self._t = state, state.k, state.t
        self._state_pub.put(codec.encode_state(state))
        return time.monotonic()

    # -- inputs ---------------------------------------------------------------------------------
    def _hover_cmd(self) -> FloatArray:
        if self._hover is not None:
            return np.full(4, self._hover)
        mass = self._state.mass if self._state is not None else float("nan")
        m = mass if math.isfinite(mass) else self._params.m
        return np.full(4, m * self._params.g / 4.0)

    def _safety_cmd(self) -> FloatArray | None:
        policy = self.request.safety
        if policy is msg.SafetyPolicy.stop:
            return None
        if policy is msg.SafetyPolicy.hold and self._last is not None:
            return self._last.rotors
        return self._hover_cmd()

    def _take(self, sample: zenoh.Sample, k: int) -> msg.RotorCommand | None:
        """A decoded command for step k, or None (counted when bad)."""
        cmd: msg.RotorCommand | None = decode_sample(sample, codec.decode_command, self.rejects)
        if cmd is None:
            return None
        if cmd.k == k:
            return cmd
        if cmd.k > k:
            self.rejects.add(Reject.future)
        elif self._last is not None and cmd.k == self._last.k:
            self.rejects.add(Reject.duplicate)
        elif self.request.realtime and (self._last is None or cmd.k > self._last.k):
            # late but newer than what we hold: it becomes the held command (sample-and-hold)
            self.stats.late_arrivals += 1
            self._last = cmd
            self._last_cmd_wall = time.monotonic()
        else:
            self.rejects.add(Reject.out_of_order)
        return None

    def _trip(self) -> FloatArray | None:
        self._tripped = True
        self._event(
            "watchdog",
            policy=self.request.safety.value,
            watchdog_s=self.request.watchdog_s,
            last_cmd_k=None if self._last is None else self._last.k,
        )
        return self._safety_cmd()

    def _await_command(self, k: int, t_sent: float, due_next: float | None) -> tuple[FloatArray | None, str]:
        """The rotor command to fly step k with, and where it came from: "cmd" (the controller's),
        "held" (realtime: the last one, this one is late), "safety" (watchdog tripped), "stop"."""
        watchdog = self.request.watchdog_s
        while True:
            if self._stop.is_set():
                return None, "stop"
            if self._tripped:
                # keep flying the safety command; a command for k takes control back. Paced: wait
                # for it until step k + 1 is due; as fast as possible: only look.
                sample = self._cmd_in.poll() if due_next is None else self._cmd_in.recv(due_next)
                if sample is None:
                    if self._stop.is_set():
                        return None, "stop"
                    cmd = self._safety_cmd()
                    return (None, "stop") if cmd is None else (cmd, "safety")
            else:
                # lock-step: quiet since state k went out; realtime: since the last command came
                quiet_since = (self._last_cmd_wall or self._t_first) if self.request.realtime else t_sent
                dog = quiet_since + watchdog
                hold_at = due_next if self.request.realtime else None  # lock-step never holds
                sample = self._cmd_in.recv(dog if hold_at is None else min(dog, hold_at))
                if sample is None:
                    if self._stop.is_set():
                        return None, "stop"
                    now = time.monotonic()
                    if now >= dog:
                        cmd = self._trip()
                        return (None, "stop") if cmd is None else (cmd, "safety")
                    if hold_at is not None and now >= hold_at:
                        self.stats.held_steps += 1
                        return (self._last.rotors if self._last is not None else self._hover_cmd()), "held"
                    continue  # a stray wake-up
            command = self._take(sample, k)
            if command is None:
                continue
            self.stats.delay.add((time.monotonic() - t_sent) * 1e6)
            self._last = command
            self._last_cmd_wall = time.monotonic()
            if self._tripped:
                self._tripped = False
                self._event("watchdog_recovered", cmd_k=k)
            return command.rotors, "cmd"

    def _apply_faults(self, k: int) -> None:
        while True:
            sample = self._fault_in.poll()
            if sample is None:
                break
            fc = decode_sample(sample, codec.decode_fault, self.rejects)
            if fc is not None:
                self._pending.append(fc)
        if not self._pending or min(f.at_k for f in self._pending) > k:
            return
        self._pending.sort(key=lambda f: f.at_k)  # stable: equal at_k keep their arrival order
        due = [f for f in self._pending if f.at_k <= k]
        self._pending = [f for f in self._pending if f.at_k > k]
        for fc in due:
            if fc.at_k < k:
                self._event("fault_late", at_k=fc.at_k, applied_k=k)
        self.plant.set_faults(due[-1].faults)
        self.stats.faults_applied += len(due)
        # what the plant now flies with, whoever sent it: the controller compares it with its own
        # schedule, so a fault it did not command shows in the run's events
        self._event("fault_applied", at_k=due[-1].at_k, faults=codec.faults_to_json(due[-1].faults))

    # -- the loop -------------------------------------------------------------------------------
    def stop(self) -> None:
        """Ask the run to end (thread-safe); it ends as failed with reason "stopped"."""
        self._stop.set()
        self._go.set()
        self._cmd_in.interrupt()

    def _watch_for_leaving(self) -> None:
        """End the run once nobody follows the state (the controller stopped or died): flying on a
        safety command for nobody would hold this node (and its process) until the watchdog's
        policy or the last step, long after the run is over for everyone else."""

        def left() -> None:
            self._left.set()
            self.stop()

        def on_status(status: zenoh.MatchingStatus) -> None:
            if not status.matching:
                left()

        self._leave_listener = self._state_pub.declare_matching_listener(on_status)
        if not has_subscriber(self._state_pub):  # it left between the start and the listener
            left()

    def _wait_for_subscriber(self, timeout: float) -> bool:
        def on_status(status: zenoh.MatchingStatus) -> None:
            if status.matching:
                self._go.set()

        listener = self._state_pub.declare_matching_listener(on_status)
        try:
            if has_subscriber(self._state_pub):
                return True
            return self._go.wait(timeout) and not self._stop.is_set()
        finally:
            listener.undeclare()

    def _until(self, due: float) -> bool:
        """Wait until time.monotonic() reaches `due`; True if a stop was requested meanwhile."""
        spin = self._spin_s
        wait = due - time.monotonic() - (spin if spin > 0 else FINAL_SLEEP_S)
        if wait > 0 and self._stop.wait(wait):
            return True
        if spin > 0:  # the busy wait `quadftc bench pacing` measures the timed sleep against
            while time.monotonic() < due:
                pass
        else:
            rest = due - time.monotonic()
            if rest > 0:
                time.sleep(rest)
        return self._stop.is_set()

    def run(self) -> msg.Phase:
        try:
            state = self.plant.state()
            if state.k != 0:
                raise PlantError(f"a run starts at k = 0, the plant is at k = {state.k}")
            if self._started():
                self._fly(state)
        except PlantError as exc:
            self._fail("plant_error", str(exc))
        except Exception as exc:  # a plant that breaks its protocol: the run fails, the node lives on
            _log.exception("plant %s, run %s", self.name, self.request.run_id)
            self._fail("internal_error", f"{type(exc).__name__}: {exc}")
        return self.phase

    def _started(self) -> bool:
        """Wait for the controller to subscribe to the state; False (the run failed) if it does not."""
        req = self.request
        if self._wait_for_subscriber(req.start_timeout_s):
            self._watch_for_leaving()
            return True
        if self._stop.is_set():
            self._fail("stopped", "stop requested before the start")
        else:
            self._fail("no_subscriber", f"nobody subscribed to {keys.state(req.run_id)} within {req.start_timeout_s} s")
        return False

    def _fly(self, state: PlantState) -> None:
        """Publish state 0, then fly each step on its command until n_steps (done) or a stop (failed)."""
        req = self.request
        self.phase = msg.Phase.running
        wall_dt = req.step_wall_s()
        t_sent = t0 = self._t_first = self._publish(state)
        k = 0
        while k < req.n_steps:
            due_next = None if wall_dt is None else t0 + (k + 1) * wall_dt
            rotors, how = self._await_command(k, t_sent, due_next)
            if how == "stop":
                if self._stop.is_set():
                    self._fail_stopped()
                else:
                    self._fail("controller_lost", f"no command for {req.watchdog_s} s (watchdog, policy stop)")
                return
            if how == "safety":
                self.stats.safety_steps += 1
            state = self._step(k, rotors)
            k = state.k
            sent = self._send(state, None if wall_dt is None else t0 + k * wall_dt)
            if sent is None:
                self._fail_stopped()
                return
            t_sent = sent
            if k % req.status_every == 0 and k < req.n_steps:
                self._status()
        self.phase = msg.Phase.done
        self._event("run_done", n_steps=req.n_steps)
        self._status(whole=True)

    def _step(self, k: int, rotors: FloatArray | None) -> PlantState:
        """Step k -> k + 1 on `rotors` (only a "stop" comes without them), with the faults due at k."""
        self._apply_faults(k)
        t_step = time.perf_counter()
        state = self.plant.step(np.asarray(rotors, dtype=float))
        self.stats.step.add((time.perf_counter() - t_step) * 1e6)
        if state.k != k + 1:
            raise PlantError(f"plant stepped from k = {k} to k = {state.k}")
        self.stats.steps = state.k
        return state

    def _send(self, state: PlantState, due: float | None) -> float | None:
        """Publish a stepped state, paced: not before `due`; the publish time, or None if a stop
        came while waiting."""
        if due is None:
            return self._publish(state)
        if self._until(due):
            return None
        t_sent = self._publish(state)
        self.stats.jitter.add((t_sent - due) * 1e6)
        return t_sent

    def _fail_stopped(self) -> None:
        if self._left.is_set():
            self._fail("controller_left", "nobody follows the state any more (the controller stopped)")
        else:
            self._fail("stopped", "stop requested")

    def _fail(self, reason: str, detail: str) -> None:
        self.phase, self.reason, self.detail = msg.Phase.failed, reason, detail
        self._event("run_failed", reason=reason, detail=detail)
        self._status(whole=True)

    def close(self) -> None:
        if self._leave_listener is not None:
            self._leave_listener.undeclare()
        self._cmd_in.close()
        self._fault_in.close()
        for pub in (self._state_pub, self._event_pub, self._status_pub):
            pub.undeclare()


class PlantNode:
    """Hosts a plant on the bus: liveliness token, start queryable, one run at a time.

    `factory(request)` gives the plant for each accepted run, at k = 0 with healthy faults; it is
    called on the node's thread, which also steps the plant (one thread touches the FMU). With
    close_after_run the plant's close() (if any) is called after each run; a factory that reuses
    its plant (quadftc.plant.fmu_factory.FmuFactory) passes False. serve() blocks (start() runs it
    in a thread); stop() ends it.
    """

    def __init__(
        self,
        session: zenoh.Session,
        name: str,
        factory: PlantFactory,
        hover_thrust_n: float | None = None,
        close_after_run: bool = True,
        chaos: ChaosConfig | None = None,
        spin_s: float = 0.0,
        info: msg.PlantInfo | None = None,
    ):
        self.session = session
        self.spin_s = spin_s  # > 0: paced runs busy-wait their last spin_s per step (benchmark baseline)
        self.chaos = chaos  # applied to every run's incoming commands (tests of fault tolerance)
        self.name = keys.check_chunk(name, "plant name")
        self.factory = factory
        self.hover_thrust_n = hover_thrust_n
        self.close_after_run = close_after_run
        self.rejects = RejectCounter()  # malformed run requests
        self.finished: list[PlantRun] = []
        self.current: PlantRun | None = None
        self._waker = Waker(name=f"quadftc-plant-{name}-waker")
        self._cond = threading.Condition()
        self._queue: list[tuple[msg.RunRequest, zenoh.Query]] = []
        self._stopped = False
        self._thread: threading.Thread | None = None
        self._queryable = session.declare_queryable(keys.plant_start(name), self._on_query)
        # before the token: whoever sees the token may ask at once
        self._info = None if info is None else session.declare_queryable(keys.plant_info(name), self._answer(info))
        self._token = session.liveliness().declare_token(keys.plant_token(name))

    @staticmethod
    def _answer(info: msg.PlantInfo) -> Callable[[zenoh.Query], None]:
        payload = codec.encode_plant_info(info)

        def reply(query: zenoh.Query) -> None:
            query.reply(query.key_expr, payload, encoding=enc("plant-info"))
            query.drop()

        return reply

    def _refuse(self, query: zenoh.Query, run_id: str, reason: str) -> None:
        reply = msg.RunReply(run_id=run_id, accepted=False, plant=self.name, reason=reason)
        query.reply_err(codec.encode_run_reply(reply), encoding=enc("run-reply"))
        query.drop()  # the final reply now, not whenever Python lets go of the object

    def _on_query(self, query: zenoh.Query) -> None:
        payload = query.payload
        try:
            if payload is None:
                raise CodecError(Reject.json, "a run request needs a JSON payload")
            request = codec.decode_run_request(payload.to_bytes())
        except CodecError as exc:
            self.rejects.add(exc)
            self._refuse(query, "?", f"bad_request: {exc}")
            return
        with self._cond:
            if self._stopped or self.current is not None or self._queue:
                busy = True
            else:
                busy = False
                self._queue.append((request, query))
                self._cond.notify()
        if busy:
            self._refuse(query, request.run_id, "busy")

    def _serve_one(self, request: msg.RunRequest, query: zenoh.Query) -> None:
        try:
            plant = self.factory(request)
        except PlantError as exc:  # the plant's own words (a MappingError, an FMI call that failed, ...)
            self._refuse(query, request.run_id, f"plant_error: {exc}")
            return
        except Exception as exc:  # any other failure to build the plant is reported to the requester too
            self._refuse(query, request.run_id, f"plant_error: {type(exc).__name__}: {exc}")
            return
        try:
            run = PlantRun(
                self.session, request, plant, self.name, self._waker, self.hover_thrust_n, self.chaos, self.spin_s
            )
        except zenoh.ZError as exc:
            self._refuse(query, request.run_id, f"bus_error: {exc}")
            return
        with self._cond:
            self.current = run
        reply = msg.RunReply(run_id=request.run_id, accepted=True, plant=self.name)
        query.reply(query.key_expr, codec.encode_run_reply(reply), encoding=enc("run-reply"))
        query.drop()
        try:
            run.run()
        finally:
            run.close()
            close = getattr(plant, "close", None) if self.close_after_run else None
            if close is not None:
                close()
            with self._cond:
                self.current = None
                self.finished.append(run)
                self._cond.notify_all()

    def serve(self) -> None:
        while True:
            with self._cond:
                while not self._queue and not self._stopped:
                    self._cond.wait()
                if self._stopped:
                    for request, query in self._queue:
                        self._refuse(query, request.run_id, "plant node stopping")
                    self._queue.clear()
                    return
                request, query = self._queue.pop(0)
            self._serve_one(request, query)

    def start(self) -> PlantNode:
        self._thread = threading.Thread(target=self.serve, name=f"quadftc-plant-{self.name}", daemon=True)
        self._thread.start()
        return self

    def wait_finished(self, n: int, timeout: float) -> bool:
        """Block until n runs have finished (event-driven); False on timeout."""
        with self._cond:
            return self._cond.wait_for(lambda: len(self.finished) >= n, timeout)

    def stop(self) -> None:
        with self._cond:
            self._stopped = True
            run = self.current
            self._cond.notify_all()
        if run is not None:
            run.stop()
        if self._thread is not None:
            self._thread.join(timeout=5.0)

    def close(self) -> None:
        self.stop()
        self._token.undeclare()
        self._queryable.undeclare()
        if self._info is not None:
            self._info.undeclare()
        self._waker.close()


def serve_plant(
    cfg: BusConfig,
    name: str,
    factory: PlantFactory,
    runs: int = 1,
    timeout: float = 3600.0,
    close_after_run: bool = True,
    chaos: ChaosConfig | None = None,
    spin_s: float = 0.0,
) -> int:
    """Host `factory`'s plant as `name` on a session of `cfg` until `runs` runs have finished (or
    timeout); returns the number finished. A process entry point (multiprocessing spawn): the
    factory must be picklable, e.g. a module-level function or quadftc.plant.fmu_factory.FmuFactory."""
    with open_session(cfg) as session:
        node = PlantNode(session, name, factory, close_after_run=close_after_run, chaos=chaos, spin_s=spin_s).start()
        try:
            node.wait_finished(runs, timeout)
            return len(node.finished)
        finally:
            node.close()
            close = getattr(factory, "close", None)
            if close is not None:
                close()
