"""The telemetry's data dictionary: served at GET /api/telemetry/columns, written in
docs/telemetry.md, and both the columns a real run records."""

from __future__ import annotations

from pathlib import Path

from tests.service.helpers import ended, short_spec, wait_for

from quadftc.sim.telemetry import dictionary_markdown

DOC = Path(__file__).resolve().parents[2] / "docs" / "telemetry.md"


def test_the_dictionary_names_every_column_a_run_records(client):
    columns = client.get("/api/telemetry/columns")
    assert columns.status_code == 200
    served = columns.json()
    run_id = client.post("/api/runs", json={"spec": short_spec(0.1)}).json()["id"]
    assert wait_for(client, run_id, ended)["status"] == "finished"
    header = client.get(f"/api/runs/{run_id}/telemetry?format=csv").text.splitlines()[0].split(",")
    assert [c["name"] for c in served] == header  # the real columns, in their order
    assert len(header) == 64
    assert all(c["unit"] and c["meaning"] for c in served)
    by_name = {c["name"]: c for c in served}
    assert by_name["p_z"]["unit"] == "m" and "z component" in by_name["p_z"]["meaning"]
    assert by_name["rotor_2"]["unit"] == "N" and "rotor 2" in by_name["rotor_2"]["meaning"]
    assert by_name["mpc_solve_ms"]["unit"] == "ms"


def test_the_docs_hold_the_same_dictionary():
    assert dictionary_markdown() in DOC.read_text(encoding="utf-8"), (
        "docs/telemetry.md is out of date: paste quadftc.sim.telemetry.dictionary_markdown() into it"
    )
