"""`quadftc plant`: host one FMU as a Zenoh plant node."""

from __future__ import annotations

import argparse
import sys
from typing import TYPE_CHECKING

from quadftc.cli import bus_options

if TYPE_CHECKING:  # the CLI imports zenoh only when a subcommand runs
    from quadftc.bus.security import BusAuth, TlsFiles
    from quadftc.bus.session import BusConfig


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--fmu", default=None, help="FMU path (default: the built-in quadrotor)")
    parser.add_argument("--mapping", default=None, help="variable mapping (TOML/JSON) for --fmu")
    parser.add_argument("--name", default="quadrotor", help="the plant's name on the bus (a service lists remote:NAME)")
    parser.add_argument(
        "--connect",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="Zenoh endpoint to connect to, e.g. the one `quadftc serve` prints (tls/HOST:PORT across machines, "
        "with --credentials and --tls-ca)",
    )
    parser.add_argument(
        "--listen",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="Zenoh endpoint to listen on (default tcp/127.0.0.1:7448 without --connect; beyond loopback only "
        "tls/..., with --credentials, --tls-certificate and --tls-key)",
    )
    parser.add_argument(
        "--t-max",
        type=_positive,
        default=None,
        metavar="N",
        help="the most thrust one rotor gives [N]: the service refuses a run whose vehicle the rotors cannot "
        "hold in a hover (default: not known, not checked)",
    )
    bus_options.configure(parser)
    parser.add_argument("--chaos-drop", type=float, default=0.0, help="drop each command with this probability")
    parser.add_argument("--chaos-delay-ms", type=float, default=0.0, help="deliver the other commands this late")
    parser.add_argument("--chaos-seed", type=int, default=0, help="seed of the chaos RNG")


def _positive(text: str) -> float:
    value = float(text)
    if not (value > 0 and value < float("inf")):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text}")
    return value


def plant_info(name: str, plant, t_max: float | None):
    """What the node tells the service about `plant` (an FmuPlant): the vehicle it flies (its
    mapped Table 1 parameters, the mapping's values for them, --t-max), and what it cannot be given."""
    from quadftc.bus.messages import PlantInfo
    from quadftc.plant.mapping import parameter_values
    from quadftc.sim.scenario import VehicleSpec

    binding = plant.binding
    vehicle = VehicleSpec.of(parameter_values(plant.model_description, binding), dict(binding.stated), "fmu")
    if t_max is not None:
        vehicle = vehicle.model_copy(update={"T_max": t_max, "source": {**vehicle.source, "T_max": "node"}})
    return PlantInfo(
        plant=name,
        vehicle=vehicle,
        missing_inputs=binding.missing_disturbance_inputs(),
        missing_initial=binding.missing_initial_state(),
    )


CONNECT_GRACE_S = 5.0  # a link to a reachable endpoint is up within moments; later than this, say so


def _warn_if_alone(session, connect: tuple[str, ...], with_credentials: bool) -> None:
    """Warn (once, on stderr) when no session has let this one in after CONNECT_GRACE_S: Zenoh
    keeps trying quietly, and a refused password looks the same as an endpoint nobody listens on."""
    import threading

    def check() -> None:
        if not list(session.info.peers_zid()) and not list(session.info.routers_zid()):
            hint = "" if with_credentials else "; a quadftc service lets plants in only with --credentials"
            print(
                f"quadftc plant: not connected to {', '.join(connect)} yet (still trying){hint}",
                file=sys.stderr,
                flush=True,
            )

    timer = threading.Timer(CONNECT_GRACE_S, check)
    timer.daemon = True
    timer.start()


def bus_config(
    listen: tuple[str, ...], connect: tuple[str, ...], auth: BusAuth | None, tls: TlsFiles | None, name: str
) -> BusConfig:
    """The plant's session. One that only listens, with credentials, runs Zenoh access control:
    only the service's user (the first line of its credentials file, the pair a service or
    `quadftc run --connect` presents) may request its runs and put commands, outer samples and
    faults; another user of that file gets nothing through. (A plant that connects has no
    username for the session it reaches, so rules by username would shut everyone out there;
    that session's own access control applies instead.)"""
    from quadftc.bus.security import listening_plant_acl
    from quadftc.bus.session import BusConfig

    acl = None
    if auth is not None and auth.credentials is not None and listen and not connect:
        acl = listening_plant_acl(auth.credentials.user, name)
    return BusConfig(listen=listen, connect=connect, auth=auth, tls=tls, access_control=acl)


def main(args: argparse.Namespace) -> int:
    """`quadftc plant --fmu PATH [--mapping FILE] [--name NAME] [--connect EP | --listen EP]
    [--t-max N] [--credentials FILE] [--tls-ca FILE | --tls-certificate FILE --tls-key FILE]
    [--chaos-drop P --chaos-delay-ms D --chaos-seed S]`.

    Without endpoints it listens on DEFAULT_PLANT_ENDPOINT (loopback). Runs until SIGINT/SIGTERM.
    It answers info queries with what a service checks a run against (plant_info).
    The chaos options drop and delay the commands it receives (ChaosConfig).
    """
    from pydantic import ValidationError

    from quadftc.bus import keys
    from quadftc.bus.chaos import ChaosConfig
    from quadftc.bus.plant_node import PlantNode
    from quadftc.bus.security import SHARED_USER
    from quadftc.bus.session import DEFAULT_PLANT_ENDPOINT, block_termination_signals, open_session
    from quadftc.params import INNER_PERIOD_S
    from quadftc.plant.fmu_factory import FmuFactory
    from quadftc.plant.interface import InitialState

    listen = tuple(args.listen) or (() if args.connect else (DEFAULT_PLANT_ENDPOINT,))
    try:
        auth, tls = bus_options.security(args, listen, tuple(args.connect))
    except ValueError as exc:
        print(f"quadftc plant: {exc}", file=sys.stderr)
        return 2
    user = auth.credentials.user if auth is not None and auth.credentials is not None else SHARED_USER
    if args.connect and user not in (SHARED_USER, args.name):  # the service would drop its announcement
        hint = f"{args.credentials} holds plant {user!r}'s credentials: use --name {user}"
        print(f"quadftc plant: {hint}", file=sys.stderr)
        return 2
    cfg = bus_config(listen, tuple(args.connect), auth, tls, args.name)
    factory = FmuFactory(args.fmu, args.mapping)
    try:
        chaos = ChaosConfig(drop=args.chaos_drop, delay_ms=args.chaos_delay_ms, seed=args.chaos_seed)
    except ValueError as exc:
        print(f"quadftc plant: {exc}", file=sys.stderr)
        return 2
    try:  # fail now, with the FMU's own message, rather than at the first run request
        plant = factory.open(dt=INNER_PERIOD_S, initial=InitialState())
    except Exception as exc:  # report any load failure and exit non-zero
        print(f"quadftc plant: cannot load the FMU: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 2
    try:
        info = plant_info(args.name, plant, args.t_max)
    except ValidationError as exc:  # a parameter the controller could not model
        problems = "; ".join(f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in exc.errors())
        print(f"quadftc plant: the FMU's vehicle parameters are out of range: {problems}", file=sys.stderr)
        factory.close()
        return 2
    wait_for_signal = block_termination_signals()
    with open_session(cfg) as session:
        node = PlantNode(session, args.name, factory, close_after_run=False, chaos=chaos, info=info).start()
        where = ", ".join(listen + tuple(f"-> {ep}" for ep in args.connect))
        print(f"quadftc plant {args.name!r} on {where}; run requests on {keys.plant_start(args.name)}", flush=True)
        if args.connect:
            _warn_if_alone(session, tuple(args.connect), with_credentials=auth is not None)
        try:
            wait_for_signal()
        finally:
            node.close()  # a run in flight ends as failed ("stopped"); its telemetry was already out
            factory.close()
    return 0
