"""A create request's overrides through the real service: a `controller` override changes only the
settings it names, the preset keeps the others."""

from __future__ import annotations

from tests.service.helpers import ended, wait_for


def test_a_controller_override_keeps_the_presets_other_settings(client):
    body = {"scenario": "paper-fault-noadapt", "controller": {"T_bar": 6}, "faults": [], "duration_s": 0.5}
    r = client.post("/api/runs", json=body)
    assert r.status_code == 201, r.text
    assert r.json()["spec"]["controller"] == {
        "kind": "lmpc",
        "profile": "paper",
        "adapt": False,
        "solver": "fast",
        "T_bar": 6.0,
        "anti_windup": None,  # the profile's (off for the paper's)
        "codegen": None,
        "gains": None,
    }
    run = wait_for(client, r.json()["id"], ended)
    assert run["status"] == "finished", run["error"]
    assert run["spec"]["controller"]["adapt"] is False and run["spec"]["controller"]["T_bar"] == 6.0


def test_an_unknown_controller_setting_is_refused(client):
    r = client.post("/api/runs", json={"scenario": "paper-fault", "controller": {"T_bar": 6, "gain": 2}})
    assert r.status_code == 422, r.text
