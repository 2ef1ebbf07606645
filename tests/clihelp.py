"""Helpers for CLI tests: run the real console entry point in a subprocess."""

from __future__ import annotations

import subprocess
import sys


def run_cli(*args, timeout=300):
    """Run ``python -m metriccoarsen ARGS``; returns CompletedProcess (text)."""
    return subprocess.run(
        [sys.executable, "-m", "metriccoarsen", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def assert_cli_error(*args, contains: str | None = None):
    """Assert exit code 2, exactly one stderr line starting with
    ``metriccoarsen: error:``, no traceback; returns the message line."""
    r = run_cli(*args)
    lines = [ln for ln in r.stderr.splitlines() if ln.strip() and not ln.startswith("metriccoarsen: warning:")]
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert "Traceback" not in r.stderr, r.stderr
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith("metriccoarsen: error:"), lines[0]
    if contains is not None:
        assert contains in lines[0], lines[0]
    return lines[0]
