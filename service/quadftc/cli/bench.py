"""`quadftc bench [all|mpc|plant|cosim|http] [--json FILE] [--quick]`: run the benchmarks that exist,
print a readable summary and write all results as one JSON document."""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import json
import math
import sys
import traceback

BENCHES = ("mpc", "plant", "cosim", "http")


def _available(name: str) -> bool:
    return importlib.util.find_spec(f"quadftc.bench.{name}") is not None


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


def _summary(name: str, res: dict) -> list[str]:
    if "error" in res:
        return [f"{name}: FAILED: {res['error']}"]
    if name == "mpc":
        from quadftc.bench.mpc import summary_lines

        return summary_lines(res)
    return _generic_lines(name, res)


def _clean(obj):
    """JSON without NaN/Infinity (null instead), so any parser reads it."""
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def main(args: argparse.Namespace) -> int:
    what = getattr(args, "what", "all") or "all"
    quick = bool(getattr(args, "quick", False))
    if what == "all":
        names = [n for n in BENCHES if _available(n)]
    elif what in BENCHES:
        if not _available(what):
            print(f"quadftc bench: the {what!r} benchmark is not available (no service.bench.{what})", file=sys.stderr)
            return 2
        names = [what]
    else:
        print(f"quadftc bench: unknown benchmark {what!r} (choose from all, {', '.join(BENCHES)})", file=sys.stderr)
        return 2

    results: dict[str, dict] = {}
    status = 0
    for name in names:
        try:
            results[name] = importlib.import_module(f"quadftc.bench.{name}").run(quick)
        except Exception as exc:  # one broken benchmark must not hide the others' results: reported, exit 1
            results[name] = {"error": f"{type(exc).__name__}: {exc}", "traceback": traceback.format_exc()}
            status = 1
        for line in _summary(name, results[name]):
            print(line)
    skipped = [n for n in BENCHES if n not in names] if what == "all" else []
    if skipped:
        print(f"(not available: {', '.join(skipped)})")

    doc = results[names[0]] if len(names) == 1 and what != "all" else results
    if getattr(args, "json", None):
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(_clean(doc), fh, indent=2)
            fh.write("\n")
        print(f"wrote {args.json}")
    return status
