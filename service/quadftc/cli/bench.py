"""`quadftc bench [all|mpc|plant|cosim|pacing|http|streams|bus|campaign|export|controller-fmu] [--json FILE]
[--quick]`:
run the benchmarks, print a readable summary and write all results as one JSON document.

Each benchmark is a module with `run(quick) -> dict`, and optionally `summary_lines(result)` for
the printed summary (otherwise every number of the result is printed)."""

from __future__ import annotations

import argparse
import importlib
import json
import sys
import traceback

BENCHES = {  # name: module, in the order `quadftc bench all` runs them
    "mpc": "quadftc.bench.mpc",
    "plant": "quadftc.bench.plant",
    "cosim": "quadftc.bench.cosim",
    "pacing": "quadftc.bench.pacing",
    "http": "quadftc.bench.http",
    "streams": "quadftc.bench.streams",
    "bus": "quadftc.bench.bus",
    "campaign": "quadftc.bench.campaign",
    "export": "quadftc.bench.export",
    "controller-fmu": "quadftc.bench.controller_fmu",
}


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "what", nargs="?", default="all", choices=["all", *BENCHES], help="the benchmark to run (default: all)"
    )
    parser.add_argument("--json", default=None, help="write the results JSON to this file")
    parser.add_argument("--quick", action="store_true", help="fewer samples (smoke test)")


def _generic_lines(name: str, res: dict) -> list[str]:
    lines = [f"{name}: {res.get('what', '')}".rstrip(": ")]

    def walk(prefix: str, obj) -> None:
        for key, val in obj.items():
            if isinstance(val, dict):
                walk(f"{prefix}{key}.", val)
            elif isinstance(val, (int, float)) and not isinstance(val, bool):
                lines.append(f"  {prefix}{key} = {val:.4g}")
            elif isinstance(val, bool):
                lines.append(f"  {prefix}{key} = {val}")

    walk("", res)
    return lines


def _summary(name: str, module, res: dict) -> list[str]:
    if "error" in res:
        return [f"{name}: FAILED: {res['error']}"]
    summary_lines = getattr(module, "summary_lines", None)
    return summary_lines(res) if summary_lines is not None else _generic_lines(name, res)


def main(args: argparse.Namespace) -> int:
    what = args.what or "all"
    if what != "all" and what not in BENCHES:
        print(f"quadftc bench: unknown benchmark {what!r} (choose from all, {', '.join(BENCHES)})", file=sys.stderr)
        return 2
    names = list(BENCHES) if what == "all" else [what]

    results: dict[str, dict] = {}
    status = 0
    for name in names:
        module = None
        try:
            module = importlib.import_module(BENCHES[name])
            results[name] = module.run(bool(args.quick))
        except Exception as exc:  # one broken benchmark must not hide the others' results: reported, exit 1
            results[name] = {"error": f"{type(exc).__name__}: {exc}", "traceback": traceback.format_exc()}
            status = 1
        for line in _summary(name, module, results[name]):
            print(line)

    doc = results[names[0]] if what != "all" else results
    if args.json:
        from quadftc.store.sqlite import finite_json  # the NaN-free JSON the service stores (null instead)

        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(finite_json(doc), fh, indent=2)
            fh.write("\n")
        print(f"wrote {args.json}")
    return status
