"""The campaign file: the documented example expands to its 12 flights, grids and seeded draws
land in the flights' specs, and a file that cannot be flown is refused with the reason."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import quadftc
from quadftc.campaign.spec import count, flights, load, parse
from quadftc.sim.presets import preset
from quadftc.sim.scenario import RotorLoE

EXAMPLE = """
name = "loe-sweep"
scenario = "paper-nominal"        # a preset, or a [spec] table with a full scenario
[[fault]]                         # added to every flight; a list is a grid dimension,
kind = "rotor_loe"                # {random = [lo, hi]} a seeded random draw
rotor = [1, 2, 3, 4]
effectiveness = [0.90, 0.95, 1.0]
at_s = 15.0
"""


def test_the_documented_example_is_four_rotors_by_three_sizes(tmp_path):
    path = tmp_path / "loe.toml"
    path.write_text(EXAMPLE)
    got = flights(load(path))
    assert len(got) == 12
    pairs = {(f.values["fault.rotor"], f.values["fault.effectiveness"]) for f in got}
    assert pairs == {(r, e) for r in (1, 2, 3, 4) for e in (0.90, 0.95, 1.0)}
    base = preset("paper-nominal")
    for f in got:
        (fault,) = f.spec.faults  # the preset has none: the campaign's one is added
        assert isinstance(fault, RotorLoE) and fault.at_s == 15.0
        assert (fault.rotor, fault.effectiveness) == (f.values["fault.rotor"], f.values["fault.effectiveness"])
        assert f.spec.initial == base.initial and f.spec.reference == base.reference


def test_the_same_file_as_json_gives_the_same_flights(tmp_path):
    import tomllib

    (tmp_path / "a.toml").write_text(EXAMPLE)
    (tmp_path / "a.json").write_text(json.dumps(tomllib.loads(EXAMPLE)))
    a, b = flights(load(tmp_path / "a.toml")), flights(load(tmp_path / "a.json"))
    assert [f.spec for f in a] == [f.spec for f in b]


RANDOM = {
    "name": "draws",
    "scenario": "paper-fault",
    "seed": 7,
    "samples": 5,
    "fault": [{"kind": "rotor_bias", "rotor": {"choice": [1, 4]}, "bias_n": {"random": [-1.0, 1.0]}, "at_s": 10.0}],
    "controller": {"T_bar": [1.5, 2.0]},
    "initial": {"p": {"random": [[10.0, -1.0, 19.0], [12.0, 1.0, 21.0]]}},
    "reference": {"kind": "paper-spiral"},
    "duration_s": 20.0,
}


def test_random_draws_are_seeded_and_land_in_the_specs():
    a, b = flights(parse(RANDOM)), flights(parse(RANDOM))
    assert len(a) == 2 * 5 == count(parse(RANDOM))
    assert [f.values for f in a] == [f.values for f in b]  # same seed, same draws
    other = flights(parse({**RANDOM, "seed": 8}))
    assert [f.values for f in other] != [f.values for f in a]
    for f in a:
        bias = f.spec.faults[-1]
        assert bias.kind == "rotor_bias" and bias.rotor in (1, 4) and -1.0 <= bias.bias_n <= 1.0
        assert bias.bias_n == f.values["fault.bias_n"]
        assert len(f.spec.faults) == len(preset("paper-fault").faults) + 1
        assert f.spec.controller.T_bar == f.values["controller.T_bar"]
        p = f.values["initial.p"]
        assert f.spec.initial.p == p and 10.0 <= p[0] <= 12.0 and 19.0 <= p[2] <= 21.0
        assert f.spec.duration_s == 20.0
    assert len({f.values["fault.bias_n"] for f in a}) == 10  # each sample draws anew


def test_a_fault_kind_can_vary():
    c = parse(
        {
            "name": "kinds",
            "scenario": "hover",
            "fault": [{"kind": ["rotor_loe", "rotor_bias"], "rotor": 2, "effectiveness": 0.8, "bias_n": 0.5}],
        }
    )
    kinds = [f.spec.faults[0] for f in flights(c)]
    assert [k.kind for k in kinds] == ["rotor_loe", "rotor_bias"]
    assert kinds[0].effectiveness == 0.8 and kinds[1].bias_n == 0.5


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"scenario": "no-such"}, "unknown scenario"),
        ({"spec": {"duration_s": 5}}, "not both"),
        ({"fault": [{"kind": "rotor_loe", "rotor": [1, 5], "effectiveness": 0.9}]}, "flight 1 (fault.rotor = 5)"),
        ({"fault": [{"kind": "rotor_loe", "rotor": 1, "effectiveness": 0.9, "at_s": 99.0}]}, "after the run's end"),
        ({"fault": [{"kind": "rotor_loe", "rotr": 1}]}, "unknown fault field(s) rotr"),
        ({"controller": {"gain": [1, 2]}}, "unknown controller field"),
        ({"samples": 0}, "samples"),
        ({"fault": [{"kind": "rotor_bias", "rotor": 1, "bias_n": {"random": [1.0]}}]}, "random needs [lo, hi]"),
        ({"name": "../etc"}, "name"),
    ],
)
def test_a_file_that_cannot_be_flown_is_refused_with_the_reason(change, message):
    with pytest.raises(ValueError, match=None) as err:
        flights(parse({**tomllib_example(), **change}))
    assert message in str(err.value)


def test_a_campaign_too_large_is_refused_before_it_is_expanded():
    big = {**tomllib_example(), "samples": 50_000}
    with pytest.raises(ValueError, match="600000 flights; at most 100000"):
        flights(parse(big))


def tomllib_example() -> dict:
    import tomllib

    return tomllib.loads(EXAMPLE)


def test_the_command_line_refuses_a_bad_file_in_one_line(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\nscenario = "paper-nominal"\n[[fault]]\nkind = "rotor_loe"\nrotor = 9\n')
    env = {**os.environ, "PYTHONPATH": str(Path(quadftc.__file__).resolve().parent.parent)}
    main = "import sys; from quadftc.cli import main; sys.exit(main())"
    got = subprocess.run([sys.executable, "-c", main, "campaign", str(bad)], env=env, capture_output=True, text=True)
    assert got.returncode == 2
    assert got.stderr.startswith("quadftc campaign: bad.toml: flight 0") and "Traceback" not in got.stderr
    assert "less than or equal to 4" in got.stderr and got.stderr.count("\n") == 1
