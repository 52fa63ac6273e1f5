import argparse
import json

from quadftc.cli.bench import main


def test_bench_mpc_quick_writes_the_promised_keys(tmp_path, capsys):
    out = tmp_path / "mpc.json"
    assert main(argparse.Namespace(what="mpc", json=str(out), quick=True)) == 0
    doc = json.loads(out.read_text())
    for key in ("median_ms", "p99_ms", "max_ms", "iterations_median", "failures"):
        assert key in doc["fast"]
    for key in ("median_ms", "p99_ms"):
        assert key in doc["ipopt"]
    assert doc["speedup"] > 1.0  # timing-dependent; the 20x target is reported, not asserted on a shared CI machine
    assert doc["max_cost_rel_diff"] < 1e-5  # same optimum: both solve to KKT tolerances of 1e-9
    assert doc["fast"]["failures_on_flight"] == 0
    assert "fast SQP" in capsys.readouterr().out


def test_bench_refuses_an_unknown_benchmark(capsys):
    assert main(argparse.Namespace(what="nope", json=None, quick=True)) == 2
    assert "unknown benchmark 'nope'" in capsys.readouterr().err
