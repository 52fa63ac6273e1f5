"""The recovery studies' part of metrics.json and report.md, from the flown outcomes only: the
controllers side by side, the tuned profile against its targets, the sensitivity of the recovery,
what the estimates can learn (identifiability) and the anti-windup CHOICE."""

from __future__ import annotations

import math

from quadftc.control.config import TUNED_GAINS, ControllerConfig
from quadftc.control.stability import check_config, constants_for
from quadftc.reproduce import recovery as rc
from quadftc.reproduce.identifiability import excitation, final_errors, mismatch
from quadftc.reproduce.studies import AXIS
from quadftc.sim.presets import PAPER_FAULT_S

# The targets the tuned profile is held to (name, metric, study, bound).
TARGETS: tuple[tuple[str, str, str, float], ...] = (
    ("paper fault: peak error after the fault", "max_err_post_fault_m", "paper-fault", 0.03),
    ("paper fault: RMSE over the run", "rmse_m", "paper-fault", 0.008),
    ("fault-free RMSE", "rmse_m", "paper-nominal", 0.001),
    ("gust: peak error after its start", "max_err_post_fault_m", "gust", 0.03),
    ("mass drop: RMSE", "rmse_m", "mass-drop", 0.002),
)
KEYS = ("rmse_m", "max_err_m", "max_err_post_fault_m", "recovery_time_s", "mean_err_last_5s_m", "mpc_fallbacks")
SETTLE_S = 1.0  # the excitation is measured from 1 s after the fault (the transient is not steady)
LAST_S = 5.0  # the mismatch is averaged over the last 5 s


def _row(o) -> dict:
    m = o.metrics
    row = {k: m.get(k) for k in KEYS}
    row.update(run=o.name, status=o.status, constraints_violated=m.get("constraints_violated", []))
    return row


# --------------------------------------------------------------------------------------------
# metrics.json
# --------------------------------------------------------------------------------------------


def comparison_doc(outcomes: dict, quick: bool, tolerance) -> dict:
    studies = {
        study: {c: _row(outcomes[rc.comparison_name(c, study)]) for c in rc.CONTROLLERS}
        for study in rc.comparison_studies(quick)
    }
    env = {}
    for c in rc.CONTROLLERS:
        pts = []
        for axis, mag in rc.envelope_points(quick):
            o = outcomes[rc.envelope_cmp_name(c, axis, mag)]
            ok, why = tolerance.judge(o.status, o.metrics)
            pts.append({"axis": axis, "magnitude": mag, "tolerated": ok, "reasons": why, **_row(o)})
        env[c] = pts
    return {
        "controllers": rc.CONTROLLER_LABELS,
        "studies": studies,
        "envelope_T_bar_N": rc.ENVELOPE_T_BAR,
        "envelope": env,
    }


def tuned_doc(comparison: dict) -> dict:
    """The tuned gains, (C1), (C2) for them, and each target against what the tuned run measured."""
    cfg = ControllerConfig.tuned()
    st = check_config(cfg)
    targets = []
    for label, key, study, bound in TARGETS:
        value = comparison["studies"].get(study, {}).get("tuned", {}).get(key)
        flown = study in comparison["studies"]
        met = (value is not None and value <= bound) if flown else None  # None: not flown (--quick)
        targets.append({"target": label, "metric": key, "study": study, "bound": bound, "value": value, "met": met})
    g, p = TUNED_GAINS, ControllerConfig.paper().gains
    changed = {k: [getattr(p, k), getattr(g, k)] for k in vars(g) if getattr(p, k) != getattr(g, k)}
    return {
        "gains_changed": changed,  # name: [paper, tuned]
        "anti_windup": cfg.anti_windup,
        "alpha": constants_for(cfg).alpha,
        "stability": {k: getattr(st, k) for k in ("c1", "c2", "c1_lhs", "c1_rhs", "c2_lhs", "c2_rhs", "lambda_min_C")},
        "targets": targets,
    }


def sensitivity_doc(outcomes: dict) -> list[dict]:
    """One row per variation (the paper's own flight first): recovery, peak, the pre-fault (nominal)
    RMSE and the final estimate errors."""
    rows = [_sens_row("paper", "—", outcomes["paper-fault"], False)]
    for v in rc.sensitivity_variations():
        name = rc.sensitivity_name(v)
        if name in outcomes:  # the quick version flies a few
            rows.append(_sens_row(v.label, v.value, outcomes[name], v.structural))
    return rows


def _sens_row(label: str, value, o, structural: bool) -> dict:
    m = o.metrics
    final = final_errors(o.telemetry) if o.telemetry is not None and o.ok else None
    return {
        "param": label,
        "value": value,
        "run": o.name,
        "status": o.status,
        "interpreted_solver": structural,
        "recovery_time_s": m.get("recovery_time_s"),
        "max_err_post_fault_m": m.get("max_err_post_fault_m"),
        "nominal_rmse_m": m.get("rmse_pre_fault_m"),
        "mpc_fallbacks": m.get("mpc_fallbacks"),
        "constraints_violated": m.get("constraints_violated", []),
        "final_estimate_errors": final,
    }


def identifiability_doc(outcomes: dict) -> dict:
    """Excitation after the fault and the mismatch over the last 5 s, for the paper and the tuned run."""
    out: dict[str, dict] = {}
    for c in ("paper", "tuned"):
        o = outcomes[rc.comparison_name(c, "paper-fault")]
        if o.telemetry is None or not o.ok:
            continue
        t_end = float(o.telemetry[-1, 1])
        out[c] = {
            "excitation": excitation(o.telemetry, PAPER_FAULT_S + SETTLE_S),
            "mismatch": mismatch(o.telemetry, t_end - LAST_S),
        }
    cfg = ControllerConfig.paper()
    g = cfg.gains
    out["inner_law_rate"] = {
        "eps": g.eps,
        "kappa_q0": g.kappa_q0,
        "effective_kappa_q0": g.eps**2 * g.kappa_q0 if cfg.inner_adapt_literal else g.eps * g.kappa_q0,
    }
    return out


def anti_windup_doc(outcomes: dict, quick: bool) -> dict:
    studies = {s: {v: _row(outcomes[rc.aw_name(v, s)]) for v in rc.AW_VARIANTS} for s in rc.aw_studies(quick)}

    def worse(a: dict, b: dict) -> bool:
        """b worse than a: a larger RMSE (beyond 0.1 mm or 1 %), or a run that did not finish."""
        if b["status"] != "finished":
            return a["status"] == "finished"
        ra, rb = a.get("rmse_m"), b.get("rmse_m")
        return ra is not None and rb is not None and rb > ra + max(1e-4, 0.01 * ra)

    aw_worse = [s for s, row in studies.items() if worse(row["paper"], row["paper+aw"])]
    return {"studies": studies, "paper_aw_worse_on": aw_worse, "never_worse": not aw_worse}


def recovery_doc(outcomes: dict, quick: bool, tolerance) -> dict:
    comparison = comparison_doc(outcomes, quick, tolerance)
    return {
        "comparison": comparison,
        "tuned": tuned_doc(comparison),
        "sensitivity": sensitivity_doc(outcomes),
        "sensitivity_quick": quick,
        "identifiability": identifiability_doc(outcomes),
        "anti_windup": anti_windup_doc(outcomes, quick),
    }


# --------------------------------------------------------------------------------------------
# report.md
# --------------------------------------------------------------------------------------------


def _mm(x) -> str:
    return "–" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{1e3 * x:.1f} mm"


def _m(x) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "–"
    return f"{x:.3f} m" if x >= 0.1 else _mm(x)


def _rec(row: dict) -> str:
    if row.get("max_err_post_fault_m") is None:
        return "–"
    r = row.get("recovery_time_s")
    return "not recovered" if r is None else f"{r:.2f} s"


def _cell(row: dict) -> str:
    if row["status"] != "finished":
        return row["status"]
    parts = [f"RMSE {_m(row['rmse_m'])}", f"peak {_m(row['max_err_m'])}"]
    if row.get("max_err_post_fault_m") is not None:
        parts.append(f"after fault {_m(row['max_err_post_fault_m'])}, recovery {_rec(row)}")
    if row.get("mpc_fallbacks"):
        parts.append(f"{row['mpc_fallbacks']} fallbacks")
    if row["constraints_violated"]:
        parts.append("violates " + ", ".join(row["constraints_violated"]))
    return "; ".join(parts)


def comparison_lines(doc: dict, figures: dict[str, str]) -> list[str]:
    cmp_ = doc["comparison"]
    names = list(cmp_["controllers"])
    L = ["## Controllers side by side: paper, tuned, no adaptation, PID\n"]
    L.append(
        "The same plant, mixer M⁻¹, input sets (6) and attitude set (4) and the same sampling (Δ = 20 ms, "
        "N = 5) for all four. *Tuned*: the paper's laws and constraints with other gains and the anti-windup "
        "CHOICE (next section). *PID*: a cascaded position P → velocity PID → attitude P → rate PID of the "
        'kind PX4 flies, with no fault knowledge (`controller.kind: "pid"`). Each cell: RMSE and peak '
        "position error over the run; after a fault also the peak after it and the recovery time into 5 cm.\n"
    )
    L.append("| study | " + " | ".join(cmp_["controllers"][c] for c in names) + " |")
    L.append("|---|" + "---|" * len(names))
    for study, row in cmp_["studies"].items():
        L.append(f"| {study} | " + " | ".join(_cell(row[c]) for c in names) + " |")
    L.append("")
    L.append(
        f"**Envelope** (Section 6.2.1's claimed maxima and more, each fault alone at 15 s, T̄ = "
        f"{cmp_['envelope_T_bar_N']:g} N; ✓ = tolerated by the envelope's criterion, else the first reason):\n"
    )
    pts = cmp_["envelope"][names[0]]
    L.append("| fault | " + " | ".join(cmp_["controllers"][c] for c in names) + " |")
    L.append("|---|" + "---|" * len(names))
    for i, p in enumerate(pts):
        a = AXIS[p["axis"]]
        label = f"{a.label} = {p['magnitude'] * a.scale:g} {a.unit}"
        cells = []
        for c in names:
            q = cmp_["envelope"][c][i]
            peak = _m(q["max_err_post_fault_m"])
            cells.append(f"✓ (peak {peak})" if q["tolerated"] else f"✗ {q['reasons'][0] if q['reasons'] else ''}")
        L.append(f"| {label} | " + " | ".join(cells) + " |")
    L.append(f"\n![controllers]({figures['controllers']})\n")
    return L


def tuned_lines(doc: dict) -> list[str]:
    t = doc["tuned"]
    st = t["stability"]
    changed = ", ".join(f"{k} {a:g} → {b:g}" for k, (a, b) in t["gains_changed"].items())
    L = ['## The tuned profile (`controller.profile: "tuned"`)\n']
    L.append(
        f"The paper's laws (10)–(29), constraints and CHOICEs with {changed}, and the anti-windup CHOICE "
        f"{'on' if t['anti_windup'] else 'off'}; λp, Q, R_q, R_T, Np and N are the paper's, so the MPC is the "
        "paper's NLP. Found by short sweeps of the Section 6 studies. Targets against the measured values:\n"
    )
    L.append("| target | bound | tuned | met |")
    L.append("|---|---|---|---|")
    for r in t["targets"]:
        met = "not flown (--quick)" if r["met"] is None else ("yes" if r["met"] else "no")
        L.append(f"| {r['target']} | {_m(r['bound'])} | {_m(r['value'])} | {met} |")
    L.append("")
    L.append(
        f"(C1), (C2) for the tuned gains, with α of (37) scaled by 1/λq to {t['alpha']:.2f} and the other "
        "constants of Section 6.1 kept (they depend on regions and Lipschitz constants the paper does not give "
        f"formulas for): (C1) {st['c1_lhs']:.4g} > {st['c1_rhs']:.4g} — {'holds' if st['c1'] else 'fails'}; "
        f"(C2) {st['c2_lhs']:.4f} ≤ {st['c2_rhs']:.4f} — {'holds' if st['c2'] else 'fails'}. They are sufficient "
        "conditions: holding, they say the tuned gains stay inside the theorem's guarantee under that reading; "
        "they say nothing about performance.\n"
    )
    return L


def anti_windup_lines(doc: dict) -> list[str]:
    aw = doc["anti_windup"]
    variants = list(rc.AW_VARIANTS)
    labels = {
        "paper": "paper's laws",
        "paper+aw": "paper + anti-windup",
        "tuned": "tuned (anti-windup on)",
        "tuned-aw-off": "tuned gains, anti-windup off",
    }
    L = ["## Anti-windup: holding the estimates while the inputs saturate\n"]
    L.append(
        "The CHOICE (`controller.anti_windup`, not in the paper) holds (17) while (18e) had to be relaxed and (27) "
        "while u_τ was scaled onto Ω_τ. Flown on the flights that saturate: the far starts, the waypoints and a "
        "vehicle 3 % heavier than the model (σ_T = 1/1.03 from 0 s: hovering takes 0.77 N of the 1.5 N above m g), "
        "and on the paper fault. The last column is the frontier of the tuned gains under the paper's laws alone.\n"
    )
    L.append("| study | " + " | ".join(labels[v] for v in variants) + " |")
    L.append("|---|" + "---|" * len(variants))
    for study, row in aw["studies"].items():
        L.append(f"| {study} | " + " | ".join(_cell(row[v]) for v in variants) + " |")
    L.append("")
    if aw["never_worse"]:
        verdict = "With the paper's gains the anti-windup is never worse on these flights"
    else:
        verdict = "With the paper's gains the anti-windup is worse on " + ", ".join(aw["paper_aw_worse_on"])
    L.append(
        verdict + " (worse: a larger RMSE by more than 1 % and 0.1 mm, or a run that did not finish); the paper "
        "profile keeps it off so that the paper's laws are what it flies.\n"
    )
    lost = [s for s, row in aw["studies"].items() if row["tuned-aw-off"]["status"] != "finished"]
    if lost:
        L.append(
            "The tuned gains need it: without it (the last column) " + ", ".join(lost) + " did not finish — "
            "their κp0 winds σ̂p0 up while the inputs saturate. That is the frontier of the tuned gains under the "
            "paper's laws alone: the spiral targets are met without the CHOICE, the saturating flights are not.\n"
        )
    return L


def sensitivity_lines(doc: dict, figures: dict[str, str]) -> list[str]:
    L = ["## What sets the recovery time: sensitivity of the paper fault\n"]
    rows = doc["sensitivity"]
    if doc.get("sensitivity_quick"):
        L.append(
            "*Quick version: only " + ", ".join(dict.fromkeys(r["param"] for r in rows[1:])) + "; the full "
            "version (`quadftc reproduce` without --quick) varies every parameter below.*\n"
        )
    L.append(
        "Each parameter at half and twice the paper's value (Q, R_q scaled whole; Np and N halved and doubled; "
        "(27) read with ε¹ instead of ε²), one at a time, on the paper fault: its first 15 s are the fault-free "
        "flight, so *nominal RMSE* is the RMSE before the fault. Final estimate errors at 30 s: |σ̂p − σp| [kg], "
        "‖σ̂p0 − σp0‖ [m/s²], ‖σ̂q0 − σq0‖ [rad/s²]. Rows marked * change the MPC's NLP and fly the same SQP "
        "interpreted instead of compiled (a compile takes minutes; the numbers agree to round-off).\n"
    )
    L.append(
        "| parameter | value | recovery (5 cm) | peak after fault | nominal RMSE | σp err | σp0 err | σq0 err | notes |"
    )
    L.append("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        f = r["final_estimate_errors"] or {}
        rec = (
            "–"
            if r["status"] != "finished"
            else ("not recovered" if r["recovery_time_s"] is None else f"{r['recovery_time_s']:.2f} s")
        )
        notes = []
        if r["status"] != "finished":
            notes.append(r["status"])
        if r["mpc_fallbacks"]:
            notes.append(f"{r['mpc_fallbacks']} fallbacks")
        if r["constraints_violated"]:
            notes.append("violates " + ", ".join(r["constraints_violated"]))
        star = "*" if r["interpreted_solver"] else ""
        L.append(
            f"| {r['param']}{star} | {r['value']} | {rec} | {_m(r['max_err_post_fault_m'])} | "
            f"{_mm(r['nominal_rmse_m'])} | "
            f"{_num(f.get('sigma_p'))} | {_num(f.get('sigma_p0'))} | {_num(f.get('sigma_q0'))} | {', '.join(notes)} |"
        )
    L.append("")
    L += _sensitivity_summary(rows)
    L.append(f"![sensitivity]({figures['sensitivity']})\n")
    return L


def _num(x) -> str:
    return "–" if x is None else f"{x:.3g}"


def _sensitivity_summary(rows: list[dict]) -> list[str]:
    """The parameters that move the peak after the fault most: the spread of the peaks of their
    values and the paper's, as a fraction of the paper's."""
    base = rows[0]["max_err_post_fault_m"]
    if base is None:
        return []
    by_param: dict[str, list[float]] = {}
    for r in rows[1:]:
        if r["max_err_post_fault_m"] is not None and r["status"] == "finished":
            by_param.setdefault(r["param"], []).append(r["max_err_post_fault_m"])
    # the spread includes the paper's own value, so a one-value variation (the ε¹ reading) counts too
    spread = sorted(((max(v + [base]) - min(v + [base])) / base, p) for p, v in by_param.items())
    top = [f"{p} ({100 * s:.0f} % of the paper's peak)" for s, p in reversed(spread[-5:])]
    flat = [p for s, p in spread if s < 0.05]
    L = [
        "Largest spread of the peak error after the fault over a parameter's values and the paper's: " + ", ".join(top)
    ]
    L[0] += "."
    if flat:
        L.append(" Less than 5 %: " + ", ".join(flat) + ".")
    out = ["".join(L) + "\n"]
    eps1 = next((r for r in rows if r["param"].startswith("(27)")), None)
    if eps1 is not None and eps1["max_err_post_fault_m"] is not None:
        out.append(
            "**Readings checked against the paper's text.** (27) is printed as σ̂˙q0(t) = ε κq0 s̆q[ki] in the "
            "standard time t, with s̆q of (22) the fast-time error, whose standard-time counterpart (28) makes "
            "s̆q = ε s_q: read literally the rate is ε² κq0 s_q, the default here. Reading the dot as the fast-time "
            f"derivative instead gives ε¹: then the peak after the fault is {_m(eps1['max_err_post_fault_m'])} "
            f"(against {_m(base)}) and the recovery {_rec(eps1)}; the results are sensitive to this reading as to "
            "a fivefold κq0 and κq. (17) is sampled at the outer instants and held over N Δ, as the paper's (17) "
            "with [ko] arguments says; its only discretisation freedom is N, in the table. The readings of (6a) "
            "(the 0.5 N tightening) and of q̄ are not varied here; the envelope and the hover bound show their effect.\n"
        )
    return out


def identifiability_lines(doc: dict, figures: dict[str, str]) -> list[str]:
    idf = doc["identifiability"]
    L = ["## Why the estimates do not approach the true values: identifiability\n"]
    if "paper" not in idf:
        return L + ["The paper-fault run did not finish; nothing to analyse.\n"]
    p = idf["paper"]
    ex, mm = p["excitation"], p["mismatch"]
    fin = mm["final"]
    rate = idf["inner_law_rate"]
    L.append(
        f"Along the spiral after the fault (from {ex['t_from_s']:g} s) the thrust u_T r_z(q) varies by only "
        f"{100 * ex['uT_rz_variation']:.2f} % of its mean, so the thrust gain 1/σp and the vertical bias σp0,z "
        f"enter (11) through almost the same regressor: the Gram matrix of [r u_T, I₃] has λ_min/λ_max = "
        f"{ex['translation_gram_ratio']:.1e}, its weakest direction "
        f"({', '.join(f'{x:+.2f}' for x in ex['translation_weakest'])}) over (1/σp, σp0,x, σp0,y, σp0,z). "
        "Only the sum is identifiable; the laws (17) find a split of it, not the truth: at 30 s "
        f"σ̂p = {fin['sigma_p']['hat']:.2f} kg (true {fin['sigma_p']['true']:.2f}) and σ̂p0,z = "
        f"{fin['sigma_p0']['hat'][2]:.2f} m/s² (true {fin['sigma_p0']['true'][2]:.2f}), yet the vertical "
        f"acceleration mismatch r u_T (1/σ̂p − 1/σp) + σ̂p0 − σp0 averages {mm['accel_mismatch_mps2'][2]:+.3f} m/s² "
        "over the last 5 s: what the controller needs is compensated.\n"
    )
    rx = ex["rotation"]["x"]
    L.append(
        f"The rotation is the same story, worse: u_τ,x holds near {rx['u_tau_mean']:+.3f} N·m (it cancels the "
        f"bias torque) with little variation, the Gram ratio of [u_τ,x, 1] is {rx['gram_ratio']:.1e}, and σq and "
        "σq0 cannot be told apart. Here the compensation is not reached either: (27d) read literally integrates "
        f"ε² κq0 s_q = {rate['effective_kappa_q0']:.2f} s⁻¹ × s_q (ε = {rate['eps']:g}, κq0 = {rate['kappa_q0']:g}), "
        f"so by 30 s σ̂q0,x is {fin['sigma_q0']['hat'][0]:.2f} rad/s² of a true {fin['sigma_q0']['true'][0]:.2f}. The "
        "rotation loop holds the rest with a steady attitude error: over the last 5 s q − qʳ averages "
        f"{mm['attitude_offset_rad'][0]:+.4f} rad in roll and {mm['attitude_offset_rad'][1]:+.4f} rad in pitch, a "
        f"tilt worth g·δ = ({mm['attitude_offset_as_accel_mps2'][0]:+.2f}, "
        f"{mm['attitude_offset_as_accel_mps2'][1]:+.2f}) "
        "m/s² of lateral thrust, and the outer law absorbs it: σ̂p0,x/y average "
        f"({mm['sigma_p0_error_mps2'][0]:+.2f}, {mm['sigma_p0_error_mps2'][1]:+.2f}) m/s² off their true ≈ 0. That "
        "is the drift of σ̂p0,x/y in Fig. 7, and the slow decay of the position error after the fault (the recovery "
        "time) is the outer law catching up with the inner loop's offset.\n"
    )
    if "tuned" in idf:
        t = idf["tuned"]["mismatch"]
        L.append(
            f"With the tuned gains (κq0 = 100, λq = 3) σ̂q0,x reaches {t['final']['sigma_q0']['hat'][0]:.2f} rad/s² "
            f"by 30 s, the attitude offset falls to {t['attitude_offset_rad'][0]:+.4f} rad and σ̂p0,x/y stay within "
            f"{max(abs(t['sigma_p0_error_mps2'][0]), abs(t['sigma_p0_error_mps2'][1])):.2f} m/s² of the truth; the "
            "vertical split stays unidentified (σ̂p0,z "
            f"{t['final']['sigma_p0']['hat'][2]:.2f} against {t['final']['sigma_p0']['true'][2]:.2f}), and "
            "does not need "
            "to be.\n"
        )
    L.append(f"![identifiability]({figures['identifiability']})\n")
    return L


def recovery_lines(doc: dict, figures: dict[str, str]) -> list[str]:
    """Every section of these studies, in reading order."""
    return (
        comparison_lines(doc, figures)
        + tuned_lines(doc)
        + identifiability_lines(doc, figures)
        + sensitivity_lines(doc, figures)
        + anti_windup_lines(doc)
    )
