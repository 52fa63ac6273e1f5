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


def test_the_pid_and_the_tuned_profile_fly_over_rest_and_a_bad_gain_is_a_422_with_its_reason(client):
    for controller in ({"kind": "pid"}, {"profile": "tuned"}):
        body = {"scenario": "paper-nominal", "controller": controller, "duration_s": 0.5}
        r = client.post("/api/runs", json=body)
        assert r.status_code == 201, r.text
        run = wait_for(client, r.json()["id"], ended)
        assert run["status"] == "finished", run["error"]
        assert {k: run["spec"]["controller"][k] for k in controller} == controller
    r = client.post("/api/runs", json={"scenario": "paper-fault", "controller": {"gains": {"kappa_p0": -1}}})
    assert r.status_code == 422 and "kappa_p0" in r.text, r.text
