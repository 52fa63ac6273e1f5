"""The pure parts of `quadftc reproduce`: study specs, the envelope's faults and bounds, the
tolerance criterion, the sweep's interval logic, the transport choice, the README markers."""

from __future__ import annotations

import argparse

import pytest

from quadftc.control.config import ControllerConfig
from quadftc.params import QuadrotorParams
from quadftc.reproduce import runner
from quadftc.reproduce.envelope import Point, Sweep, Tolerance, bounds_for, hover_inputs, make_sweeps
from quadftc.reproduce.report import README_END, README_START, update_readme
from quadftc.reproduce.studies import AXES, anchor, envelope_faults, envelope_run, envelope_spec, figure_runs
from quadftc.sim.presets import paper_fault_events, preset
from quadftc.sim.scenario import RotorBias, WrenchFault
from quadftc.sim.verdict import verdict

P = QuadrotorParams()
MG = P.m * P.g


def test_study_names_are_unique_and_specs_validate():
    runs = figure_runs(quick=False) + [
        envelope_run(s.axis, m, s.combined, s.T_bar) for s in make_sweeps(quick=False) for m in s.grid
    ]
    names = [r.name for r in runs]
    assert len(names) == len(set(names))
    assert all(r.spec.name == r.name for r in runs)
    assert {"paper-nominal", "paper-fault", "paper-fault-noadapt", "gust-noadapt", "mass-drop-noadapt"} <= set(names)


def test_every_grid_holds_its_anchor():
    for s in make_sweeps(quick=False) + make_sweeps(quick=True):
        assert anchor(s.axis, s.combined) in s.grid, s.key


def test_the_combined_sweep_at_its_anchor_is_the_paper_fault():
    assert envelope_faults("loe", anchor("loe", True), True) == paper_fault_events()
    assert envelope_faults("thrust", 0.0, True) == paper_fault_events()


def test_alone_faults_are_one_wrench_fault_and_keep_the_other_fields_nominal():
    (f,) = envelope_faults("thrust", -1.5, False)
    assert isinstance(f, WrenchFault) and f.sigma_T0 == -1.5 and f.sigma_T == 1.0 and f.sigma_tau0 == [0.0] * 3
    (f,) = envelope_faults("loe", 0.2, False)
    assert f.sigma_T == pytest.approx(0.8) and f.sigma_tau == [pytest.approx(0.8)] * 3 and f.sigma_T0 == 0.0
    faults = envelope_faults("torque", 1.0, True)
    assert sum(isinstance(x, RotorBias) for x in faults) == 2
    (w,) = [x for x in faults if isinstance(x, WrenchFault)]
    assert w.sigma_T == 0.9 and w.sigma_tau0[0] == pytest.approx(2**-0.5) and w.sigma_tau0[2] == 0.0


def test_envelope_spec_sets_T_bar_and_keeps_the_paper_set_up():
    spec = envelope_spec("loe", 0.06, False, 6.0)
    base = preset("paper-nominal")
    assert spec.controller.T_bar == 6.0 and spec.first_fault_s == 15.0
    assert spec.reference == base.reference and spec.initial == base.initial and spec.duration_s == base.duration_s


def test_hover_bound_is_the_paper_notes_7_2_percent_at_T_bar_2():
    sweep = next(s for s in make_sweeps(False) if s.key == "T=2/alone/loe")
    b = bounds_for(sweep)
    assert b["physical"][0] == 0.0
    assert b["physical"][1] == pytest.approx(2.0 / (MG + 2.0), abs=1e-8)  # m g/(1 - L) - m g <= T-bar
    assert round(100 * b["physical"][1], 1) == 7.2
    assert b["command_set"][1] == pytest.approx(1.5 / (MG + 1.5), abs=1e-8)  # Omega_T: T-bar - 0.5 N


def test_hover_bounds_of_the_thrust_and_of_the_paper_fault():
    thrust = next(s for s in make_sweeps(False) if s.key == "T=2/alone/thrust")
    assert bounds_for(thrust)["physical"] == pytest.approx((-2.0, 2.0), abs=1e-8)
    # inside the paper fault (T = 0.9 u_T + 2 N) a loss below about 2 % asks for u_T < m g - 1.5 N
    loe = next(s for s in make_sweeps(False) if s.key == "T=2/combined/loe")
    lo, hi = bounds_for(loe)["command_set"]
    assert lo == pytest.approx(1 - (MG - 2.0) / (MG - 1.5), abs=1e-8)
    assert hi == pytest.approx(1 - (MG - 2.0) / (MG + 1.5), abs=1e-8)
    u_T, u_tau = hover_inputs("loe", 0.1, True, ControllerConfig.paper())
    assert u_T == pytest.approx((MG - 2.0) / 0.9)
    assert u_tau == pytest.approx([-P.l / 0.9, -P.l / 0.9, 0.0])  # the bias torque [l, l, 0] of rotors 1, 4


def _metrics(peak=0.1, last5=0.02, violated=(), solves=150, fallbacks=0, fault_time=15.0):
    return {
        "fault_time_s": fault_time,
        "max_err_post_fault_m": peak,
        "mean_err_last_5s_m": last5,
        "constraints_violated": list(violated),
        "mpc_solves_after_fault": solves,
        "mpc_fallbacks_after_fault": fallbacks,
    }


@pytest.mark.parametrize(
    "status, metrics, ok, why",
    [
        ("finished", _metrics(), True, ""),
        ("failed", _metrics(), False, "run failed"),
        (
            "lost",
            {**_metrics(peak=None), "outcome_reason": "lost at 3 s: the state is no longer finite"},
            False,
            "no longer finite",
        ),
        ("finished", _metrics(peak=0.51), False, "peak error"),
        ("finished", _metrics(last5=0.19), False, "last 5 s"),  # the paper fault without adaptation
        ("finished", _metrics(fallbacks=8), False, "fell back"),
        ("finished", _metrics(fallbacks=7), True, ""),  # 7 <= 5 % of 150
        ("finished", _metrics(violated=["attitude"]), False, "attitude"),
    ],
)
def test_tolerance_criterion(status, metrics, ok, why):
    tolerated, reasons = Tolerance().judge(status, metrics)
    assert tolerated is ok
    assert (not why and not reasons) or any(why in r for r in reasons)


@pytest.mark.parametrize(
    "status, metrics, outcome, why",
    [
        ("finished", _metrics(), "recovered", "recovered from the fault at 15.00 s"),
        ("finished", _metrics(last5=0.19), "degraded", "mean error over the last 5 s 0.19 m > 0.1 m"),
        # without a fault the start's peak does not count, the rest does
        ("finished", _metrics(peak=None, fault_time=None, solves=None, fallbacks=None), "tracked", "no fault"),
        ("finished", _metrics(peak=None, last5=0.3, fault_time=None), "degraded", "no fault; mean error"),
        ("stopped", _metrics(), "recovered", "stopped at"),
        ("failed", _metrics(), None, "the run failed"),
    ],
)
def test_verdict_is_the_tolerance_of_the_flight(status, metrics, outcome, why):
    got, reason = verdict(status, {**metrics, "mpc_solves": 150, "mpc_fallbacks": 0, "sim_time_s": 20.0})
    assert got == outcome and why in reason


def _sweep(flags: dict[float, bool], axis="thrust", combined=False) -> Sweep:
    s = Sweep(axis, combined, 2.0, tuple(sorted(flags)))
    s.points = {m: Point(m, f"r{m}", ok, [], None, None, None, None, None) for m, ok in flags.items()}
    return s


def test_interval_grows_from_the_anchor_and_refines_both_edges():
    s = _sweep({-2.0: False, -1.0: True, 0.0: True, 1.0: True, 2.0: False, 3.0: True})
    iv = s.interval()
    assert (iv["lo"], iv["hi"], iv["lo_fail"], iv["hi_fail"]) == (-1.0, 1.0, -2.0, 2.0)
    assert iv["isolated"] == [3.0]  # tolerated again beyond a failure: reported, not counted
    assert s.refinements() == [-1.5, 1.5]


def test_interval_of_a_failing_anchor_is_empty_and_a_grid_end_has_no_failure():
    assert _sweep({0.0: False, 1.0: True}).interval()["lo"] is None
    iv = _sweep({0.0: True, 1.0: True}).interval()
    assert iv["hi"] == 1.0 and iv["hi_fail"] is None
    assert _sweep({0.0: True, 1.0: True}).refinements() == []


def test_axes_claims_are_the_papers():
    assert {a.key: a.claim for a in AXES} == {"loe": 0.17, "thrust": 3.2, "torque": 1.6}


def test_transports_are_zenoh_and_inproc():
    assert [runner.resolve_transport(name).name for name in ("zenoh", "inproc")] == ["zenoh", "inproc"]
    with pytest.raises(ValueError):
        runner.resolve_transport("carrier-pigeon")


def test_cli_wires_reproduce_lazily():
    from quadftc.cli import build_parser

    args = build_parser().parse_args(["reproduce", "--quick", "--jobs", "2"])
    assert args.quick and args.jobs == 2 and args.transport == "zenoh" and args.out == "out/reproduce"
    assert callable(args.func) and isinstance(args, argparse.Namespace)


def test_readme_section_is_replaced_between_the_markers_only(tmp_path):
    readme = tmp_path / "README.md"
    readme.write_text("# title\n\nkeep me\n")
    section = f"{README_START}\nfirst\n{README_END}\n"
    update_readme(readme, section)
    update_readme(readme, section.replace("first", "second"))
    text = readme.read_text()
    assert text.startswith("# title\n\nkeep me\n") and text.count(README_START) == 1
    assert "second" in text and "first" not in text


def test_zenoh_transport_flies_the_same_numbers_as_inproc(quadrotor_fmu):
    from quadftc.reproduce.studies import Run

    spec = preset("paper-fault").with_overrides(name="short-fault", faults=paper_fault_events(at_s=1.0))
    spec = spec.model_copy(update={"duration_s": 3.0})
    run = Run("short-fault", spec)
    over_zenoh = runner.fly_one(run, "zenoh", str(quadrotor_fmu))
    inproc = runner.fly_one(run, "inproc", str(quadrotor_fmu))
    assert over_zenoh.status == inproc.status == "finished"
    timing = {"mpc_solve_ms_median", "mpc_solve_ms_p99"}  # wall clock, differs between any two flights
    assert {k: v for k, v in over_zenoh.metrics.items() if k not in timing} == {
        k: v for k, v in inproc.metrics.items() if k not in timing
    }
    assert over_zenoh.extra == inproc.extra
