"""Shared fixtures. Plant: the built-in Quadrotor FMU and the RigidBodyWrench test FMU
(tests/plant/fixtures/: other names, units, a wrench input, a fail_time parameter), each built
once per session into a temporary cache (never the source tree, never the user's cache)."""

from __future__ import annotations

import os
from pathlib import Path

import httpx
import pytest

from quadftc.plant.build import ModelSpec, build_model
from quadftc.plant.fmu_vars import make_table


@pytest.fixture(scope="session")
def fmu_cache(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("fmu-cache")


@pytest.fixture(scope="session")
def quadrotor_fmu(fmu_cache) -> Path:
    from quadftc.plant.build import build_model, quadrotor_spec

    return build_model(quadrotor_spec(), cache=fmu_cache)


@pytest.fixture(scope="session")
def quadrotor_fmu3(fmu_cache) -> Path:
    """The same model built as an FMI 3.0 Co-Simulation FMU (its own glue, the same model.c)."""
    from quadftc.plant.build import build_model, quadrotor_spec

    return build_model(quadrotor_spec(), cache=fmu_cache, fmi=3)


FIXTURES = Path(__file__).parent / "plant" / "fixtures"
RIGIDBODY_MAPPING = FIXTURES / "rigidbody.toml"


def _rigidbody_rows():
    par = lambda name, start, unit, what: (name, "parameter", "fixed", start, unit, what)  # noqa: E731
    inp = lambda name, unit, what: (name, "input", "continuous", 0.0, unit, what)  # noqa: E731
    out = lambda name, unit, what: (name, "output", "continuous", None, unit, what)  # noqa: E731
    # Defaults deliberately differ from Table 1: the runner must set them through the mapping.
    return [
        par("mass", 1.0, "kg", "mass"),
        par("J.x", 0.01, "kg.m2", "inertia x"),
        par("J.y", 0.01, "kg.m2", "inertia y"),
        par("J.z", 0.02, "kg.m2", "inertia z"),
        par("grav", 9.81, "m/s2", "gravity"),
        par("step", 1e-3, "s", "fixed RK4 step"),
        par("fail_time", 1e30, "s", "doStep returns fmi2Error once a substep would end after this time"),
        par("crash_time", 1e30, "s", "doStep kills its process (SIGSEGV) once a substep would end after this time"),
        par("init.x_mm", 0.0, "mm", "initial x"),
        par("init.y_mm", 0.0, "mm", "initial y"),
        par("init.alt_msl", 100.0, "m", "initial altitude above sea level (z + 100 m)"),
        par("init.vx", 0.0, "m/s", "initial vx"),
        par("init.vy", 0.0, "m/s", "initial vy"),
        par("init.vz", 0.0, "m/s", "initial vz"),
        inp("F.lift", "N", "thrust along body z"),
        inp("M.roll", "N.m", "roll moment"),
        inp("M.pitch", "N.m", "pitch moment"),
        inp("M.yaw", "N.m", "yaw moment"),
        out("pos.x_mm", "mm", "x"),
        out("pos.y_mm", "mm", "y"),
        out("alt_msl", "m", "z + 100 m"),
        out("vel.x", "m/s", "vx"),
        out("vel.y", "m/s", "vy"),
        out("vel.z", "m/s", "vz"),
        out("att.roll_deg", "deg", "roll"),
        out("att.pitch_deg", "deg", "pitch"),
        out("att.yaw_deg", "deg", "yaw"),
        out("rate.p", "rad/s", "body rate x"),
        out("rate.q", "rad/s", "body rate y"),
        out("rate.r", "rad/s", "body rate z"),
    ]


RIGIDBODY_SPEC = ModelSpec(
    identifier="RigidBodyWrench",
    description="test FMU: rigid body driven by a wrench, renamed variables, other units",
    variables=make_table(_rigidbody_rows()),
    model_dir=FIXTURES / "RigidBodyWrench",
)


@pytest.fixture(scope="session")
def rigidbody_fmu(fmu_cache) -> Path:
    return build_model(RIGIDBODY_SPEC, cache=fmu_cache)


@pytest.fixture(scope="session")
def rigidbody_mapping() -> Path:
    return RIGIDBODY_MAPPING


@pytest.fixture(scope="session", autouse=True)
def _no_user_settings(tmp_path_factory):
    """No test reads the developer's settings file or QUADFTC_* environment (a QUADFTC_TOKEN would
    lock the tests out of their own service); the FMU cache aside."""
    with pytest.MonkeyPatch.context() as mp:
        for name in list(os.environ):
            if name.startswith("QUADFTC_") and name != "QUADFTC_CACHE":
                mp.delenv(name)
        mp.setenv("QUADFTC_CONFIG", str(tmp_path_factory.getbasetemp() / "no-settings.toml"))
        yield


@pytest.fixture
def client(service):
    """An HTTP client of the suite's `service` fixture (tests/service, tests/hardening)."""
    with httpx.Client(base_url=service, timeout=60) as c:
        yield c


@pytest.fixture
def endpoint() -> str:
    """A free loopback TCP endpoint for a Zenoh session."""
    from quadftc.bus.session import loopback_endpoint

    return loopback_endpoint()


@pytest.fixture
def pair(endpoint):
    """Two real Zenoh peer sessions: the first listens on `endpoint`, the second connects to it."""
    from quadftc.bus.session import BusConfig, loopback_peer, open_session

    a = open_session(BusConfig(listen=(endpoint,)))
    b = open_session(loopback_peer(endpoint))
    try:
        yield a, b
    finally:
        b.close()
        a.close()
