"""The MCAP export of a real 30 s flight, read back with the mcap reader: every value is the CSV
export's, the Foxglove channels hold the pose, the paths and the events, and writing it is fast."""

from __future__ import annotations

import io
import json
import statistics
import time

import jsonschema
import numpy as np
import pytest
from mcap.reader import make_reader
from tests.export.mcap_read import assert_same_table, read_messages, table_from_csv, table_from_mcap

from quadftc.api.event_text import with_description
from quadftc.control.geometry import euler_zyx_to_wxyz
from quadftc.engine.inprocess import fly
from quadftc.export import RunLog, write_run
from quadftc.export.mcap_log import column_groups
from quadftc.sim.presets import preset
from quadftc.sim.telemetry import COLUMNS, span


@pytest.fixture(scope="module")
def flight(quadrotor_fmu) -> RunLog:
    result = fly(preset("paper-fault"), fmu_path=quadrotor_fmu)
    assert result.telemetry.n == 1500  # 30 s at Δ = 0.02 s
    return RunLog(
        run_id="r1",
        rows=result.telemetry.data.copy(),
        events=[with_description({"source": "scenario", **e}) for e in result.events],
        name=result.spec.name,
        status=result.status.value,
        metrics=result.metrics,
    )


def _export(log: RunLog, fmt) -> bytes:
    out = io.BytesIO()
    write_run(log, fmt, out)
    return out.getvalue()


def test_every_value_equals_the_csv_export(flight):
    mcap, csv_text = _export(flight, "mcap"), _export(flight, "csv").decode()
    assert_same_table(table_from_mcap(mcap), table_from_csv(csv_text))
    assert_same_table(table_from_mcap(mcap), flight.rows)


def test_log_times_are_the_steps_simulation_times(flight):
    messages = read_messages(_export(flight, "mcap"))
    t = flight.rows[:, COLUMNS.index("t")]
    for topic in ("/quadftc/state", "/vehicle/pose", "/tf"):
        assert [ns for ns, _ in messages[topic]] == [round(x * 1e9) for x in t], topic


def test_non_finite_cells_survive(flight):
    rows = flight.rows.copy()
    rows[3, COLUMNS.index("mpc_cost")] = np.inf
    rows[4, COLUMNS.index("mpc_cost")] = -np.inf
    rows[5, COLUMNS.index("mass")] = np.nan
    log = RunLog(run_id="r2", rows=rows[:10])
    assert_same_table(table_from_mcap(_export(log, "mcap")), rows[:10])


def test_foxglove_channels(flight):
    data = _export(flight, "mcap")
    messages = read_messages(data)
    p, q = flight.rows[:, span("p")], flight.rows[:, span("q")]
    poses = messages["/vehicle/pose"]
    assert len(poses) == len(flight.rows)
    last = poses[-1][1]["pose"]
    np.testing.assert_array_equal([last["position"][a] for a in "xyz"], p[-1])
    wxyz = euler_zyx_to_wxyz(q[-1])
    np.testing.assert_array_equal([last["orientation"][a] for a in "wxyz"], wxyz)
    tf = messages["/tf"][0][1]
    assert (tf["parent_frame_id"], tf["child_frame_id"]) == ("world", "quadrotor")

    # the flown path: strips that join end to start and together pass through every position
    strips = [m["entities"][0]["lines"][0]["points"] for _, m in messages["/vehicle/path"]]
    path = [s[0] for s in strips[:1]] + [pt for s in strips for pt in s[1:]]
    np.testing.assert_array_equal([[pt[a] for a in "xyz"] for pt in path], p)
    ids = [m["entities"][0]["id"] for _, m in messages["/vehicle/path"]]
    assert len(set(ids)) == len(ids)  # distinct ids: Foxglove keeps every strip
    (reference,) = messages["/reference/path"]
    points = reference[1]["entities"][0]["lines"][0]["points"]
    np.testing.assert_array_equal([[pt[a] for a in "xyz"] for pt in points], flight.rows[:, span("pd")])

    logs = [m for _, m in messages["/events"]]
    assert len(logs) == len(flight.events) == 3  # the paper's fault: two rotor biases and a wrench loss
    assert all(m["timestamp"] == {"sec": 15, "nsec": 0} and m["level"] == 3 for m in logs)
    assert "rotor 1 bias +1.00 N" in logs[0]["message"]


def test_messages_follow_their_schemas(flight):
    reader = make_reader(io.BytesIO(_export(flight, "mcap")))
    checked = set()
    for schema, channel, message in reader.iter_messages():
        if channel.topic in checked and channel.topic != "/events":
            continue
        jsonschema.validate(json.loads(message.data), json.loads(schema.data))
        checked.add(channel.topic)
    names = {s.name for s in reader.get_summary().schemas.values()}
    assert {"foxglove.PoseInFrame", "foxglove.FrameTransform", "foxglove.SceneUpdate", "foxglove.Log"} <= names
    assert checked == {"/vehicle/pose", "/tf", "/vehicle/path", "/reference/path", "/events"} | {
        t for t, _, _ in column_groups()
    }


def test_metadata_names_the_run(flight):
    reader = make_reader(io.BytesIO(_export(flight, "mcap")))
    (meta,) = list(reader.iter_metadata())
    assert meta.name == "run" and meta.metadata["scenario"] == "paper-fault"
    assert str(flight.metrics["rmse_m"]) in meta.metadata["metrics"]


def test_a_30_s_run_exports_in_under_a_second(flight):
    times = []
    for _ in range(5):
        t0 = time.process_time()
        _export(flight, "mcap")
        times.append(time.process_time() - t0)
    # the bound in CPU time, the median of five: the suite shares two cores, and wall time
    # there measures the other processes (quadftc bench export reports both clocks)
    assert statistics.median(times) < 1.0, times
