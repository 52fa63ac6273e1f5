"""A remote plant node tells the service what an upload's check would: the vehicle its FMU flies
(the controller models it), the disturbances it has no inputs for and the starts it cannot be
given (refused at the request with the upload's words), and the rotors' thrust limit (a vehicle
they cannot hold in a hover is refused with the arithmetic). Two real `quadftc plant` processes
on a real service's bus."""

from __future__ import annotations

import json
import signal
import time

import httpx
import pytest
from tests.service.helpers import ended, plant_node, running_server, short_spec, wait_for

from quadftc.bus.session import free_tcp_port
from quadftc.params import QuadrotorParams
from quadftc.plant import mapping as sig

pytestmark = [pytest.mark.slow]

TABLE1 = QuadrotorParams()
HEAVIER = round(TABLE1.m * 1.05, 6)  # 5 % heavier [kg]
# rotor commands, state, the mass output and the Table 1 parameters; the start without the body
# rates, and no disturbance inputs (wind, mass rate)
SIGNALS = (*sig.ROTOR_COMMANDS, *sig.STATE, *sig.INITIAL_STATE[:9], *sig.MASS, *sig.PARAMETERS)


def _listed(client: httpx.Client, names: set[str]) -> dict[str, dict]:
    deadline = time.monotonic() + 15  # liveliness and the info reply reach the service within moments
    while True:
        plants = {p["id"]: p for p in client.get("/api/plants").json()}
        if all(plants.get(f"remote:{n}", {}).get("info") for n in names):
            return plants
        assert time.monotonic() < deadline, f"the remote plants never showed up with their info: {plants}"
        time.sleep(0.05)


def test_a_remote_node_gives_its_vehicle_and_its_limits(tmp_path, quadrotor_fmu):
    mapping = tmp_path / "rig.json"
    mapping.write_text(json.dumps({"signals": {s: s for s in SIGNALS}, "parameters": {"m": HEAVIER}}))
    zenoh_ep = f"tcp/127.0.0.1:{free_tcp_port()}"
    with running_server(tmp_path / "data", zenoh_listen=[zenoh_ep]) as (url, _):
        creds = tmp_path / "data" / "bus" / "credentials"
        nodes = [
            plant_node(quadrotor_fmu, "rig", zenoh_ep, creds, "--mapping", str(mapping)),
            plant_node(quadrotor_fmu, "weak", zenoh_ep, creds, "--t-max", "2"),
        ]
        try:
            for node in nodes:
                assert "quadftc plant" in node.stdout.readline()  # serving
            with httpx.Client(base_url=url, timeout=60) as client:
                plants = _listed(client, {"rig", "weak"})
                info = plants["remote:rig"]["info"]
                assert info["vehicle"]["m"] == HEAVIER and info["vehicle"]["source"]["m"] == "fmu"
                assert sorted(info["missing_inputs"]) == ["mass_rate", "wind"]
                assert info["missing_initial"] == list(sig.INITIAL_STATE[9:])

                gust = {"kind": "gust", "at_s": 0.2, "duration_s": 0.2, "peak_n": [1.0, 0.0, 0.0]}
                r = client.post("/api/runs", json={"plant": "remote:rig", "spec": short_spec(1.0, faults=[gust])})
                assert r.status_code == 422
                no_wind = "it has no wind inputs (wind_x, wind_y, wind_z)"  # as for an upload
                assert r.json()["detail"] == f"a gust fault cannot be applied to plant 'rig' (remote node): {no_wind}"
                spinning = short_spec(1.0, initial={"p": [0, 0, 1], "v": [0, 0, 0], "omega": [0.1, 0, 0]})
                r = client.post("/api/runs", json={"plant": "remote:rig", "spec": spinning})
                assert r.status_code == 422
                assert "cannot start this run: it has no initial-state parameters for omega0_x = 0.1" in r.text

                r = client.post("/api/runs", json={"plant": "remote:weak", "scenario": "paper-nominal"})
                assert r.status_code == 422
                assert "m g = 2.618 × 9.81 = 25.68 N needs more than the 4 × T_max = 4 × 2 = 8 N" in r.json()["detail"]
                assert plants["remote:weak"]["info"]["vehicle"]["source"]["T_max"] == "node"

                r = client.post("/api/runs", json={"plant": "remote:rig", "spec": short_spec(1.0), "mode": "lockstep"})
                assert r.status_code == 201, r.text
                run = wait_for(client, r.json()["id"], ended)
                assert run["status"] == "finished", run["error"]
                vehicle = run["metrics"]["vehicle"]
                assert vehicle["m"] == HEAVIER and vehicle["source"]["m"] == "fmu"  # the node's FMU flies it
                assert vehicle["l"] == TABLE1.l and vehicle["source"]["l"] == "fmu"
                assert vehicle["mpc"] == "interpreted"  # another mass than the compiled solver's constants
                page = client.get(f"/api/runs/{run['id']}/telemetry", params={"start": 10, "limit": 1}).json()
                assert page["rows"][0]["mass"] == pytest.approx(HEAVIER, rel=1e-12)  # what the FMU flew
                # the controller modelled the vehicle it flew: the hover holds. Measured in-process on
                # this plant: 4.0 cm off after the second with the Table 1 mass, 0.0 with its own;
                # 1 cm lies between with room for rounding
                assert run["metrics"]["max_err_m"] < 0.01, run["metrics"]["max_err_m"]
        finally:
            for node in nodes:
                node.send_signal(signal.SIGTERM)
            for node in nodes:
                node.wait(timeout=10)
