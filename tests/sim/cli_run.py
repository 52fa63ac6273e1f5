"""`quadftc run` as a user types it, in a child process: the metrics it writes with --json."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path


def run_metrics(fmu: Path, out: Path, *args: str) -> dict:
    """Fly `quadftc run ARGS --fmu FMU --json OUT`; its metrics, after checking it exited 0."""
    cmd = [sys.executable, "-m", "quadftc.cli", "run", *args, "--fmu", str(fmu), "--json", str(out)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    return json.loads(out.read_text())
