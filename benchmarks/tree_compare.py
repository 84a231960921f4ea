"""Helpers of the before/after benchmarks (``--baseline``): export a commit's tree, run a measurement in it.

Both trees are measured in child processes of one run, so a change of the machine's load hits both;
each child prints one line ``RESULT <json>``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def export_tree(ref: str, dest: Path) -> Path:
    """The source tree of git commit ``ref`` in ``dest`` (``git archive``; kept for later runs)."""
    if not (dest / "pavement").is_dir():
        dest.mkdir(parents=True, exist_ok=True)
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", ref], check=True, capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", str(dest)], input=archive, check=True)
    return dest


def run_child(tree: Path, code: str) -> dict:
    """Run ``code`` in a fresh interpreter with ``tree`` first on the path; returns its ``RESULT`` json."""
    env = dict(os.environ, PYTHONPATH=str(tree))
    r = subprocess.run([sys.executable, "-c", code], cwd=str(tree), env=env, capture_output=True, text=True)
    lines = [ln for ln in r.stdout.splitlines() if ln.startswith("RESULT ")]
    if r.returncode != 0 or not lines:
        raise RuntimeError(f"measurement in {tree} failed:\n{r.stderr[-3000:]}")
    return json.loads(lines[-1][7:])
