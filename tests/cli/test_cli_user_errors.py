"""The command line as a user meets it: a mistake in what they give is one line on stderr with a
hint and a non-zero exit (never a traceback); every option says what it does."""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

from quadftc.cli.main import build_parser
from quadftc.store.sqlite import Store

REPO = Path(__file__).resolve().parents[2]


def quadftc(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "quadftc.cli", *args], cwd=REPO, capture_output=True, text=True, timeout=timeout
    )


def assert_one_line_error(done: subprocess.CompletedProcess, command: str, *words: str) -> str:
    assert done.returncode == 2, (done.returncode, done.stderr)
    assert "Traceback" not in done.stderr, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    line = lines[0]
    assert line.startswith(f"quadftc {command}: error: "), line
    for word in words:
        assert word in line, line
    return line


def test_a_missing_fmu_is_one_line(tmp_path):
    missing = tmp_path / "nowhere.fmu"
    done = quadftc("run", "--scenario", "hover", "--duration", "0.1", "--fmu", str(missing))
    assert_one_line_error(done, "run", "cannot read FMU", str(missing), "--fmu takes")


def test_a_bad_mapping_is_one_line(tmp_path):
    mapping = tmp_path / "map.toml"
    mapping.write_text('[signals]\nT1 = "no_such_variable"\n')
    done = quadftc("run", "--scenario", "hover", "--duration", "0.1", "--mapping", str(mapping))
    assert_one_line_error(done, "run", "no_such_variable", "no such variable", "mapping file's format")


def test_a_data_directory_in_use_is_one_line(tmp_path):
    store = Store(tmp_path / "quadftc.sqlite3")
    store.open()  # holds the data directory as a running service does
    try:
        done = quadftc("serve", "--port", "0", "--viser-port", "0", "--data", str(tmp_path))
    finally:
        store.close()
    assert_one_line_error(done, "serve", "in use by another quadftc service", "another --data")


def test_every_option_has_help_and_the_command_says_what_it_is():
    parser = build_parser()
    missing = []

    def walk(p: argparse.ArgumentParser, path: str) -> None:
        for action in p._actions:
            if isinstance(action, argparse._SubParsersAction):
                for name, sub in action.choices.items():
                    walk(sub, f"{path} {name}")
            elif not isinstance(action, argparse._HelpAction) and not action.help:
                missing.append(f"{path} {'/'.join(action.option_strings) or action.dest}")

    walk(parser, "quadftc")
    assert missing == []
    done = quadftc("--help", timeout=30)
    assert done.returncode == 0
    assert "co-simulates a quadrotor plant" in done.stdout and "quadftc COMMAND --help" in done.stdout
