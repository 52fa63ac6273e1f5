"""`quadftc run`: fly a scenario and print its metrics as JSON."""

from __future__ import annotations

import argparse
import json
import sys

from quadftc.cli import bus_options

# quadftc.control.config.CONTROLLER_KINDS, spelled out so that the parser does not load the
# controller (CasADi) to print its help; a test holds the two equal
CONTROLLER_CHOICES = ("lmpc", "pid")
PROFILE_CHOICES = ("paper", "tuned")  # quadftc.control.config.PROFILES, likewise


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", default="paper-fault", help="preset name (see --list)")
    parser.add_argument("--list", action="store_true", help="list the scenario presets and exit")
    parser.add_argument("--no-adapt", action="store_true", help="adaptation off (the paper's comparison)")
    parser.add_argument(
        "--controller",
        choices=CONTROLLER_CHOICES,
        default=None,
        help="lmpc: the paper's adaptive MPC (default); pid: the cascaded PID baseline",
    )
    parser.add_argument(
        "--profile",
        choices=PROFILE_CHOICES,
        default=None,
        help="paper: the Section 6 gains (the scenario's default); tuned: the same laws with other gains",
    )
    parser.add_argument("--json", default=None, help="write the metrics JSON to this file")
    parser.add_argument("--telemetry", default=None, help="write every inner-step sample to this CSV")
    parser.add_argument("--mcap", default=None, help="write the run as MCAP (opens in Foxglove) to this file")
    parser.add_argument(
        "--transport",
        choices=["inproc", "zenoh"],
        default="inproc",
        help="inproc: controller and FMU in this process (default); zenoh: the plant as a Zenoh participant",
    )
    parser.add_argument("--solver", choices=["fast", "ipopt"], default=None, help="MPC solver")
    parser.add_argument("--duration", type=float, default=None, help="override the scenario's duration [s]")
    parser.add_argument("--fmu", default=None, help="fly another FMU instead of the built-in one")
    parser.add_argument("--mapping", default=None, help="variable mapping (TOML/JSON) for --fmu")
    parser.add_argument("--connect", action="append", default=[], help="zenoh endpoint(s) to connect to")
    parser.add_argument("--listen", action="append", default=[], help="zenoh endpoint(s) to listen on")
    parser.add_argument("--plant", default="quadrotor", help="name of the remote plant node (with --connect)")
    parser.add_argument(
        "--no-pin",
        action="store_true",
        help="zenoh: do not pin the lock-step run to one CPU (pinning saves cross-CPU wake-ups)",
    )
    bus_options.configure(parser)


def resolve_spec(args: argparse.Namespace):
    """The preset with the command-line overrides, re-validated (a shorter duration may cut a fault)."""
    from quadftc.sim.presets import preset

    controller = {"adapt": False} if args.no_adapt else {}
    if args.solver:
        controller["solver"] = args.solver
    if args.controller:
        controller["kind"] = args.controller
    if args.profile:
        controller["profile"] = args.profile
    return preset(args.scenario).with_overrides(controller=controller, duration_s=args.duration)


def fmu_vehicle(fmu: str, mapping: str | None):
    """The vehicle an FMU flies (its mapped Table 1 parameters, the mapping's values for them):
    the controller models it. A mapping error propagates to the one-line user error."""
    from quadftc.plant.runner import vehicle_parameters
    from quadftc.sim.scenario import VehicleSpec

    from_fmu, set_by_mapping = vehicle_parameters(fmu, mapping)
    return VehicleSpec.of(from_fmu, set_by_mapping, given_by="fmu")


def check_fmu(spec, fmu: str, mapping: str | None) -> None:
    """Refuse before the flight what the FMU cannot fly, in the service's words (a ValueError):
    a fault it has no inputs for (it would fail the run at the fault's time), a start it cannot
    be told."""
    from pathlib import Path

    from quadftc.plant.runner import bound

    _, binding = bound(fmu, mapping)
    why = _refusal(spec, binding.missing_disturbance_inputs(), binding.missing_initial_state(), repr(Path(fmu).name))
    if why is not None:
        raise ValueError(f"{why}; fly another scenario, or map the FMU's variables for them in --mapping")


def _refusal(spec, missing_inputs, missing_initial, name: str) -> str | None:
    from quadftc.sim.core import start_refusal
    from quadftc.sim.faults import refusal

    why = next((w for f in spec.faults if (w := refusal(f, missing_inputs, name)) is not None), None)
    return why or start_refusal(spec, missing_initial, name)


NODE_WAIT_S = 10.0  # how long the node's token is waited for before its info is asked


def with_node(spec, cfg, name: str):
    """`spec` with the vehicle remote plant node `name` flies, as the service takes it; a
    ValueError for a run the node cannot fly (a fault or start it cannot take, a vehicle its
    rotors cannot hold in a hover). A node not seen, or silent, leaves `spec` as it is: the
    flight then says what it says of a node it cannot reach."""
    from quadftc.bus.ctrl_node import wait_for_plant
    from quadftc.bus.directory import ask_plant_info
    from quadftc.bus.session import open_session

    with open_session(cfg) as session:
        info = ask_plant_info(session, name) if wait_for_plant(session, name, NODE_WAIT_S) else None
    if info is None:
        return spec
    label = f"{name!r} (remote node)"
    why = info.vehicle.hover_refusal()
    why = f"plant {label}: {why}" if why else _refusal(spec, info.missing_inputs, info.missing_initial, label)
    if why is not None:
        raise ValueError(f"{why}; fly another scenario")
    return spec.with_overrides(vehicle=info.vehicle)


def main(args: argparse.Namespace) -> int:
    from pydantic import ValidationError

    from quadftc.sim.core import RunStatus
    from quadftc.sim.presets import PRESETS

    if args.list:
        for name, spec in PRESETS.items():
            print(f"{name:22s} {spec.description}")
        return 0
    try:
        spec = resolve_spec(args)
        if args.fmu is not None:
            spec = spec.with_overrides(vehicle=fmu_vehicle(args.fmu, args.mapping))
            check_fmu(spec, args.fmu, args.mapping)
    except ValidationError:
        raise  # a spec the overrides made invalid: one line per problem (quadftc.cli.main.user_error)
    except (KeyError, ValueError) as exc:
        print(f"quadftc run: {exc}", file=sys.stderr)
        return 2
    if args.transport == "zenoh":
        from quadftc.bus.affinity import default_cpu
        from quadftc.engine.zenoh import fly_zenoh

        try:
            auth, tls = bus_options.security(args, tuple(args.listen), tuple(args.connect))
            if args.connect and not args.listen and args.fmu is None:  # a node of its own: its vehicle
                from quadftc.bus.session import BusConfig

                spec = with_node(spec, BusConfig(connect=tuple(args.connect), auth=auth, tls=tls), args.plant)
        except ValueError as exc:
            print(f"quadftc run: {exc}", file=sys.stderr)
            return 2
        result = fly_zenoh(
            spec,
            fmu_path=args.fmu,
            mapping=args.mapping,
            connect=args.connect,
            listen=args.listen,
            plant=args.plant,
            pin_cpu=None if args.no_pin else default_cpu(),
            auth=auth,
            tls=tls,
        )
    else:
        from quadftc.engine.inprocess import fly

        result = fly(spec, fmu_path=args.fmu, mapping=args.mapping)
    out = {
        "scenario": spec.name,
        "status": result.status.value,
        "error": result.error,
        "wall_s": round(result.wall_s, 3),
        **result.metrics,
    }
    text = json.dumps(out, indent=2)
    print(text)
    if args.json:
        with open(args.json, "w") as fh:
            fh.write(text + "\n")
    if args.telemetry:
        result.telemetry.to_csv(args.telemetry)
    if args.mcap:
        _write_mcap(result, args.mcap)
    return 0 if result.status is RunStatus.finished else 1


def _write_mcap(result, path: str) -> None:
    """The flight as MCAP through the one export module (events described as the service does)."""
    from quadftc.api.event_text import with_description
    from quadftc.export import RunLog, write_run

    log = RunLog(
        run_id=result.spec.name,
        rows=result.telemetry.data,
        events=[with_description({"source": "scenario", **e}) for e in result.events],
        name=result.spec.name,
        status=result.status.value,
        metrics=result.metrics,
    )
    with open(path, "wb") as fh:
        write_run(log, "mcap", fh)
