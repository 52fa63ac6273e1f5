"""The controller side of the lock-step protocol (see service.bus.lockstep).

ControllerRun: the inner loop (and the outer loop, inline or as a separate OuterNode) of one run,
with plant-loss detection. request_run / wait_for_plant: find and start a plant node.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import zenoh

from quadftc.bus import codec, keys
from quadftc.bus.codec import CodecError, Reject, RejectCounter
from quadftc.bus.inbox import Inbox, Waker
from quadftc.bus.lockstep import (
    BLOCK,
    FaultsAt,
    InnerFn,
    OuterFn,
    PlantRefused,
    PlantUnavailable,
    decode_sample,
    enc,
    split_inner,
)
from quadftc.bus.messages import (
    Estimates,
    Event,
    FaultCommand,
    Phase,
    RotorCommand,
    RunReply,
    RunRequest,
    Status,
)
from quadftc.bus.session import summarize_us
from quadftc.plant.interface import Faults, PlantState

if TYPE_CHECKING:  # the controller's type; importing it loads CasADi, which a plant process does not need
    from quadftc.control.outer import OuterSample


def wait_for_plant(session: zenoh.Session, name: str, timeout: float, also: threading.Event | None = None) -> bool:
    """Block until plant `name`'s liveliness token is visible (event-driven); False on timeout.
    `also`, if given, is an event the caller sets to end the wait early (e.g. its child died); it
    is set here too when the plant shows up."""
    seen = also if also is not None else threading.Event()
    found: list[int] = []

    def on_token(sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.PUT:
            found.append(1)
            seen.set()

    sub = session.liveliness().declare_subscriber(keys.plant_token(name), on_token, history=True)
    try:
        seen.wait(timeout)
        return bool(found)
    finally:
        sub.undeclare()


def request_run(session: zenoh.Session, plant: str, request: RunRequest, timeout: float = 10.0) -> RunReply:
    """Send a run request to plant node `plant`; raises PlantUnavailable if refused or unanswered."""
    replies = session.get(
        keys.plant_start(plant), payload=codec.encode_run_request(request), encoding=enc("run-request"), timeout=timeout
    )
    for reply in replies:
        payload = reply.result.payload  # the sample's, or the error reply's
        try:
            answer = codec.decode_run_reply(payload.to_bytes())
        except CodecError:  # e.g. Zenoh's own "Timeout" error reply
            raise PlantUnavailable(f"plant {plant!r} gave no run reply: {payload.to_bytes()[:200]!r}") from None
        if not answer.accepted:
            raise PlantRefused(plant, request.run_id, answer.reason)
        return answer
    raise PlantUnavailable(f"no plant {plant!r} answered on {keys.plant_start(plant)} within {timeout} s")


@dataclass(frozen=True)
class RunOutcome:
    """How a run ended on the controller side, with everything it received and sent."""

    run_id: str
    phase: Phase  # done or failed
    reason: str  # "" when done; "plant_lost", "plant_failed: ...", "state_timeout", "outer_timeout", ...
    states: tuple[PlantState, ...]
    commands: tuple[RotorCommand, ...]
    outers: tuple[OuterSample, ...]  # what the outer loop returned (inline) or sent (OuterNode)
    estimates: tuple[Estimates, ...]
    rejects: dict[str, int]
    stats: dict[str, dict[str, float]]  # inner, outer, period: summarize_us of their microseconds
    plant_events: tuple[Event, ...] = ()
    plant_status: Status | None = None  # the plant's last status
    detected_at: float | None = None  # time.monotonic() when a failure was detected
    inner_samples: tuple[object, ...] = ()  # what the inner loop returned at each step, as it returned it


LOST_GRACE_S = 0.25  # how long a vanished plant's final status may trail its liveliness DELETE [s]


class _PlantWatch:
    """Liveliness + status + events of the plant of one run, from Zenoh callbacks."""

    def __init__(self, session: zenoh.Session, run_id: str, plant: str | None, on_problem: Callable[[], None]):
        self.lost_reason = ""
        self.detected_at: float | None = None
        self.events: list[Event] = []
        self.status: Status | None = None
        self.rejects = RejectCounter()
        self._on_problem = on_problem
        self.on_event: Callable[[Event], None] | None = None  # called with every plant event as it comes
        self._lock = threading.Lock()
        self._final = threading.Event()
        self._subs = [
            session.declare_subscriber(keys.status(run_id), self._on_status),
            session.declare_subscriber(keys.events(run_id), self._on_event),
        ]
        if plant is not None:
            token = session.liveliness().declare_subscriber(keys.plant_token(plant), self._on_token, history=True)
            self._subs.append(token)

    def _problem(self, reason: str) -> None:
        with self._lock:
            if self.lost_reason:
                return
            self.lost_reason, self.detected_at = reason, time.monotonic()
        self._on_problem()

    def _on_token(self, sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.DELETE:
            # A plant that fails publishes its status, then leaves: the two come on different keys,
            # and the DELETE can be handed over first. Its own account is the one to report, so
            # the loss waits a moment for it (a plant that said it was done may leave freely).
            timer = threading.Timer(LOST_GRACE_S, self._lost)
            timer.daemon = True
            timer.start()

    def _lost(self) -> None:
        if not self._final.is_set():
            self._problem("plant_lost")

    def _on_status(self, sample: zenoh.Sample) -> None:
        st = decode_sample(sample, codec.decode_status, self.rejects)
        if st is None or st.source != "plant":
            return
        self.status = st
        if st.phase in (Phase.done, Phase.failed):
            self._final.set()
        if st.phase is Phase.failed:
            reason, detail = st.stats.get("reason", ""), st.stats.get("detail", "")
            why = f"{reason}: {detail}" if reason and detail else reason
            self._problem(f"plant_failed: {why}" if why else "plant_failed")

    def wait_final(self, timeout: float) -> Status | None:
        """The plant's final status (phase done or failed), waiting up to timeout; None if none came."""
        return self.status if self._final.wait(timeout) else None

    def _on_event(self, sample: zenoh.Sample) -> None:
        ev = decode_sample(sample, codec.decode_event, self.rejects)
        if ev is not None:
            self.events.append(ev)
            if self.on_event is not None:
                self.on_event(ev)

    def close(self) -> None:
        for sub in self._subs:
            sub.undeclare()


class _StateFollower:
    """The plant state stream of a run, strictly k = 0, 1, 2, ... with timeouts and loss detection."""

    def __init__(self, session: zenoh.Session, run_id: str, plant: str | None, waker: Waker, state_timeout_s: float):
        self.rejects = RejectCounter()
        self.timeout = state_timeout_s
        self.inbox = Inbox(session, keys.state(run_id), waker)
        self.watch = _PlantWatch(session, run_id, plant, self.interrupt)
        self.expected = 0
        self._extra: list[Inbox] = []

    def also_interrupt(self, inbox: Inbox) -> None:
        self._extra.append(inbox)

    def interrupt(self) -> None:
        self.inbox.interrupt()
        for inbox in self._extra:
            inbox.interrupt()

    def next(self) -> tuple[PlantState | None, str]:
        """The next state, or (None, why)."""
        deadline = time.monotonic() + self.timeout
        while True:
            sample = self.inbox.recv(deadline)
            if sample is None:
                if self.watch.lost_reason:
                    return None, self.watch.lost_reason
                if self.inbox.interrupted:
                    return None, "stopped"
                self.watch._problem("state_timeout")
                return None, "state_timeout"
            state = decode_sample(sample, codec.decode_state, self.rejects)
            if state is None:
                continue
            if state.k < self.expected:
                self.rejects.add(Reject.duplicate if state.k == self.expected - 1 else Reject.out_of_order)
                continue
            if state.k > self.expected:
                self.rejects.add(Reject.future)
                continue
            self.expected += 1
            return state, ""

    def close(self) -> None:
        self.inbox.close()
        self.watch.close()


@dataclass(slots=True)
class _RunRecord:
    """What one ControllerRun.run has received, sent and timed so far."""

    fault_key: object  # key() of the faults last commanded
    latest: OuterSample | None = None  # the outer sample the inner loop uses
    last: PlantState | None = None
    t_prev: float | None = None  # perf_counter() at the previous state
    states: list[PlantState] = field(default_factory=list)
    cmds: list[RotorCommand] = field(default_factory=list)
    outers: list[OuterSample] = field(default_factory=list)
    ests: list[Estimates] = field(default_factory=list)
    inners: list[object] = field(default_factory=list)
    inner_us: list[float] = field(default_factory=list)
    outer_us: list[float] = field(default_factory=list)
    period_us: list[float] = field(default_factory=list)


class ControllerRun:
    """The controller side of one run: the inner loop, with the outer loop either inline (`outer`
    given: computed here and published) or a separate participant (`outer` None: an OuterNode
    publishes on ctrl/outer and this waits for the sample of each outer instant).

    Declare (construct) before the run request is sent; then start() and run().
    state_timeout_s (default: 1 s, or 3 paced steps if that is longer) bounds the wait for each
    state; the plant's liveliness token usually reports a lost plant much sooner.
    `faults_at(k)`, if given, is the fault schedule: whenever it changes, a fault command for
    at_k = k is published before the command of step k (so it acts exactly at k).
    `on_state(state)` is called for every state received (e.g. for live telemetry);
    `on_plant_event(event)` for every event the plant publishes (from a Zenoh callback thread).
    `before_state(k)`, if given, is called before the state of step k is awaited: a caller that
    paces the flight to the wall clock sleeps there, so the state is waiting when it wakes and
    one wake-up serves the step.
    """

    def __init__(
        self,
        session: zenoh.Session,
        request: RunRequest,
        inner: InnerFn,
        N: int,
        outer: OuterFn | None = None,
        plant: str | None = None,
        faults_at: FaultsAt | None = None,
        state_timeout_s: float | None = None,
        outer_timeout_s: float = 1.0,
        on_state: Callable[[PlantState], None] | None = None,
        keep: bool = True,
        on_plant_event: Callable[[Event], None] | None = None,
        before_state: Callable[[int], None] | None = None,
    ):
        if not (isinstance(N, int) and N >= 1):
            raise ValueError(f"N must be a positive integer, got {N!r}")
        self.session = session
        self.request = request
        self.plant = plant
        self.inner, self.outer, self.N = inner, outer, N
        self.faults_at = faults_at
        self.on_state = on_state
        self.before_state = before_state
        # keep every state, command, outer sample, estimate and inner result for the outcome; a caller
        # that records its own telemetry (a run engine) passes False, so a long run's memory stays flat
        self.keep = keep
        self.outer_timeout_s = outer_timeout_s
        self._waker = Waker(name=f"quadftc-ctrl-{request.run_id}-waker")
        rid = request.run_id
        if state_timeout_s is None:
            state_timeout_s = max(1.0, 3 * (request.step_wall_s() or 0.0))
        self.follower = _StateFollower(session, rid, plant, self._waker, state_timeout_s)
        self.follower.watch.on_event = on_plant_event
        self.rejects = self.follower.rejects
        self._outer_in: Inbox | None = None
        if outer is None:
            self._outer_in = Inbox(session, keys.outer(rid), self._waker)
            self.follower.also_interrupt(self._outer_in)
        self._cmd_pub = session.declare_publisher(
            keys.cmd(rid), encoding=enc(codec.Schema.COMMAND), congestion_control=BLOCK, express=True
        )
        self._outer_pub = (
            session.declare_publisher(
                keys.outer(rid), encoding=enc(codec.Schema.OUTER), congestion_control=BLOCK, express=True
            )
            if outer
            else None
        )
        self._est_pub = session.declare_publisher(keys.est(rid), encoding=enc(codec.Schema.ESTIMATES))
        self._fault_pub = session.declare_publisher(keys.fault(rid), encoding=enc("fault"), congestion_control=BLOCK)
        self._events_pub = session.declare_publisher(keys.events(rid), encoding=enc("event"))

    def start(self, timeout: float = 10.0) -> RunReply:
        if self.plant is None:
            raise ValueError("start() needs the plant's name (ControllerRun(plant=...))")
        return request_run(self.session, self.plant, self.request, timeout)

    def stop(self) -> None:
        self.follower.interrupt()

    def wait_plant_final(self, timeout: float = 2.0) -> Status | None:
        """The plant's final status of this run (it follows the last state), or None after timeout."""
        return self.follower.watch.wait_final(timeout)

    def _await_outer(self, k: int) -> OuterSample | None:
        deadline = time.monotonic() + self.outer_timeout_s
        inbox = self._outer_in
        assert inbox is not None, "declared in __init__ when the outer loop is not inline"
        while True:
            sample = inbox.recv(deadline)
            if sample is None:
                return None
            o = decode_sample(sample, codec.decode_outer, self.rejects)
            if o is None:
                continue
            if o.k == k:
                return o
            self.rejects.add(Reject.future if o.k > k else Reject.out_of_order)

    def run(self) -> RunOutcome:
        rec = _RunRecord(fault_key=Faults().key())
        phase, reason = self._follow(rec)
        if phase is Phase.failed:
            self._publish_failure(rec.last, reason)
        return self._outcome(rec, phase, reason)

    def _follow(self, rec: _RunRecord) -> tuple[Phase, str]:
        """Answer every plant state with a command until the last step or a failure: (phase, reason)."""
        while True:
            if self.before_state is not None:
                self.before_state(self.follower.expected)
            state, why = self.follower.next()
            if state is None:
                return Phase.failed, why
            self._received(rec, state)
            k = state.k
            if k >= self.request.n_steps:
                return Phase.done, ""
            if self.faults_at is not None:
                self._publish_faults(rec, k, self.faults_at(k))
            if k % self.N == 0:
                failed = self._outer_step(rec, state)
                if failed:
                    return Phase.failed, failed
            elif rec.latest is None:
                return Phase.failed, f"the first step must be an outer step (k % N == 0), got k = {k}"
            self._inner_step(rec, state)

    def _received(self, rec: _RunRecord, state: PlantState) -> None:
        t_now = time.perf_counter()
        if rec.t_prev is not None:
            rec.period_us.append((t_now - rec.t_prev) * 1e6)
        rec.t_prev = t_now
        if self.keep:
            rec.states.append(state)
        rec.last = state
        if self.on_state is not None:
            self.on_state(state)

    def _publish_faults(self, rec: _RunRecord, k: int, f: Faults) -> None:
        """A fault command acting at k, when the schedule changed."""
        key = f.key()
        if key != rec.fault_key:
            self._fault_pub.put(codec.encode_fault(FaultCommand(at_k=k, faults=f)))
            rec.fault_key = key

    def _outer_step(self, rec: _RunRecord, state: PlantState) -> str:
        """The outer sample of step k, computed and published or awaited: "" or why there is none."""
        k = state.k
        t0 = time.perf_counter()
        if self.outer is not None:
            latest = self.outer(k, state.t, state.p, state.v)
            if latest.k != k:
                raise ValueError(f"outer loop returned a sample for k={latest.k} at step {k}")
            assert self._outer_pub is not None, "declared in __init__ with the inline outer loop"
            self._outer_pub.put(codec.encode_outer(latest))
        else:
            awaited = self._await_outer(k)
            if awaited is None:
                return self.follower.watch.lost_reason or "outer_timeout"
            latest = awaited
        rec.latest = latest
        rec.outer_us.append((time.perf_counter() - t0) * 1e6)
        if self.keep:
            rec.outers.append(latest)
        return ""

    def _inner_step(self, rec: _RunRecord, state: PlantState) -> None:
        """The inner loop's command (and estimates) for this state, published."""
        assert rec.latest is not None, "an outer step comes first"
        k = state.k
        t0 = time.perf_counter()
        result = self.inner(k, state.q, state.omega, rec.latest)
        cmd, est = split_inner(result, k, state.t)
        rec.inner_us.append((time.perf_counter() - t0) * 1e6)
        self._cmd_pub.put(codec.encode_command(cmd))
        if est is not None:
            self._est_pub.put(codec.encode_estimates(est))
        if self.keep:
            rec.inners.append(result)
            rec.cmds.append(cmd)
            if est is not None:
                rec.ests.append(est)

    def _publish_failure(self, last: PlantState | None, reason: str) -> None:
        ev = Event(
            k=last.k if last else 0,
            t=last.t if last else 0.0,
            source="controller",
            kind="run_failed",
            detail={"reason": reason},
        )
        self._events_pub.put(codec.encode_event(ev))

    def _outcome(self, rec: _RunRecord, phase: Phase, reason: str) -> RunOutcome:
        watch = self.follower.watch
        rejects = self.rejects.as_dict()
        for name, value in watch.rejects.as_dict().items():
            rejects[f"watch_{name}"] = value
        stats = {
            "inner": summarize_us(rec.inner_us),
            "outer": summarize_us(rec.outer_us),
            "period": summarize_us(rec.period_us),
        }
        return RunOutcome(
            run_id=self.request.run_id,
            phase=phase,
            reason=reason,
            states=tuple(rec.states),
            commands=tuple(rec.cmds),
            outers=tuple(rec.outers),
            estimates=tuple(rec.ests),
            rejects=rejects,
            stats=stats,
            plant_events=tuple(watch.events),
            plant_status=watch.status,
            detected_at=watch.detected_at,
            inner_samples=tuple(rec.inners),
        )

    def close(self) -> None:
        self.follower.close()
        if self._outer_in is not None:
            self._outer_in.close()
        for pub in (self._cmd_pub, self._outer_pub, self._est_pub, self._fault_pub, self._events_pub):
            if pub is not None:
                pub.undeclare()
        self._waker.close()


class OuterNode:
    """The outer loop as a separate participant: follows the plant state of a run and publishes
    an outer sample at every outer instant (k % N == 0). Construct before the run request."""

    def __init__(
        self,
        session: zenoh.Session,
        run_id: str,
        n_steps: int,
        outer: OuterFn,
        N: int,
        plant: str | None = None,
        state_timeout_s: float = 1.0,
    ):
        self.outer, self.N, self.n_steps = outer, N, n_steps
        self._waker = Waker(name=f"quadftc-outer-{run_id}-waker")
        self.follower = _StateFollower(session, run_id, plant, self._waker, state_timeout_s)
        self._pub = session.declare_publisher(
            keys.outer(run_id), encoding=enc(codec.Schema.OUTER), congestion_control=BLOCK, express=True
        )
        self.published = 0

    def run(self) -> tuple[Phase, str]:
        while True:
            state, why = self.follower.next()
            if state is None:
                return Phase.failed, why
            if state.k >= self.n_steps:
                return Phase.done, ""
            if state.k % self.N == 0:
                sample = self.outer(state.k, state.t, state.p, state.v)
                self._pub.put(codec.encode_outer(sample))
                self.published += 1

    def stop(self) -> None:
        self.follower.interrupt()

    def close(self) -> None:
        self.follower.close()
        self._pub.undeclare()
        self._waker.close()
