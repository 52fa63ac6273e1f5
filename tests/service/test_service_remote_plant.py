"""A remote plant node announced over Zenoh is listed by the service and flies a run."""

from __future__ import annotations

import signal
import time
from pathlib import Path

import httpx
from tests.service.helpers import ended, plant_node, running_server, short_spec, wait_for

from quadftc.bus.session import free_tcp_port
from quadftc.engine.inprocess import fly
from quadftc.sim.scenario import ScenarioSpec

ROOT = Path(__file__).resolve().parents[2]


def test_remote_plant_node_is_listed_and_flies_like_the_built_in_one(tmp_path, quadrotor_fmu):
    zenoh_ep = f"tcp/127.0.0.1:{free_tcp_port()}"
    with running_server(tmp_path / "data", zenoh_listen=[zenoh_ep]) as (url, _):
        # the bus accepts only plants that authenticate: the service's file
        node = plant_node(quadrotor_fmu, "rig", zenoh_ep, tmp_path / "data" / "bus" / "credentials")
        try:
            assert "quadftc plant" in node.stdout.readline()  # serving
            with httpx.Client(base_url=url, timeout=60) as client:
                deadline = time.monotonic() + 10  # liveliness reaches the service within moments
                while "remote:rig" not in [p["id"] for p in client.get("/api/plants").json()]:
                    assert time.monotonic() < deadline, "the remote plant never showed up"
                    time.sleep(0.05)
                spec = short_spec(3.0)
                made = client.post("/api/runs", json={"spec": spec, "mode": "lockstep", "plant": "remote:rig"})
                assert made.status_code == 201, made.text
                run = wait_for(client, made.json()["id"], ended)
                assert run["status"] == "finished", run
                expected = fly(ScenarioSpec.model_validate(spec), fmu_path=quadrotor_fmu).metrics
                assert run["metrics"]["rmse_m"] == expected["rmse_m"]  # the same flight, bit for bit
                unknown = client.post("/api/runs", json={"spec": spec, "plant": "remote:nobody"})
                assert unknown.status_code == 422 and "nobody" in unknown.text
        finally:
            node.send_signal(signal.SIGTERM)
            node.wait(timeout=10)
