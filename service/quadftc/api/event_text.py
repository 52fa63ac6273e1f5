"""Each event's one-line human description (the `description` of an event in the API), written
once here for the dashboard, the 3D view and anything else that shows events."""

from __future__ import annotations

from pydantic import TypeAdapter, ValidationError

from quadftc.sim.scenario import ClearFaults, FaultSpec, Gust, MassRate, RotorBias, RotorLoE, WrenchFault

_FAULT: TypeAdapter[FaultSpec] = TypeAdapter(FaultSpec)


def fault_spec(event: dict):
    """The FaultSpec an event records, or None for non-fault events (e.g. run_failed)."""
    try:
        return _FAULT.validate_python({"kind": event.get("kind"), **(event.get("params") or {})})
    except ValidationError:
        return None


def _v(x) -> str:
    return "(" + ", ".join(f"{float(c):g}" for c in x) + ")"


def describe(event: dict) -> str:
    """What the event does, e.g. 'rotor 1 bias +1.00 N' (no time)."""
    kind, p = event.get("kind"), event.get("params") or {}
    spec = fault_spec(event)
    if isinstance(spec, RotorLoE):
        return f"rotor {spec.rotor} effectiveness {spec.effectiveness:.2f}"
    if isinstance(spec, RotorBias):
        return f"rotor {spec.rotor} bias {spec.bias_n:+.2f} N"
    if isinstance(spec, WrenchFault):
        parts = [f"σT={spec.sigma_T:g}", f"στ={_v(spec.sigma_tau)}"]
        if spec.sigma_T0:
            parts.append(f"σT0={spec.sigma_T0:+g} N")
        if any(spec.sigma_tau0):
            parts.append(f"στ0={_v(spec.sigma_tau0)} N·m")
        return "wrench " + " ".join(parts)
    if isinstance(spec, Gust):
        return f"gust {_v(spec.peak_n)} N over {spec.duration_s:g} s ({spec.profile})"
    if isinstance(spec, MassRate):
        return f"mass rate {spec.rate_kg_s:+.4f} kg/s"
    if isinstance(spec, ClearFaults):
        return "clear all faults"
    if kind == "run_failed":
        return f"run failed: {p.get('reason', '')}"
    if kind == "run_lost":
        return f"vehicle {p.get('reason', 'lost')}"
    if kind == "saturation_start":
        return f"{p.get('input')} command on its bound ({float(p.get('bound', 0.0)):g} {p.get('unit', '')})"
    if kind == "saturation_end":
        share, span_s = 100.0 * float(p.get("on_bound_frac", 0.0)), float(p.get("duration_s", 0.0))
        return f"{p.get('input')} command off its bound (on it {share:.0f} % of {span_s:.2f} s)"
    if kind == "foreign_fault":
        return f"a fault this run did not command reached the plant (applied at step {p.get('applied_k')})"
    return f"{kind} {p}"


def with_description(event: dict) -> dict:
    """A copy of the event with its `description` (kept if it has one, described once otherwise)."""
    return {**event, "description": event["description"] if "description" in event else describe(event)}
