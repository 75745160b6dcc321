"""Before and after in the same run: time this checkout against an earlier revision.

A benchmark that supports ``--baseline REV`` measures its figures in child processes, once
with this checkout's ``src/`` and once with REV's (extracted with ``git archive``), several
rounds interleaved so that machine load affects both alike, and prints both with their
ratio. The child prints its figures as one JSON line.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def revision_src(rev: str) -> Path:
    """``src/`` of git revision ``rev``, extracted once into the temporary directory."""
    sha = subprocess.run(["git", "rev-parse", "--short", rev], cwd=ROOT, check=True,
                         capture_output=True, text=True).stdout.strip()  # fmt: skip
    dest = Path(tempfile.gettempdir()) / f"auralservo-{sha}"
    if not (dest / "src").is_dir():
        dest.mkdir(parents=True, exist_ok=True)
        archive = subprocess.run(["git", "archive", "--format=tar", sha, "src"], cwd=ROOT,
                                 check=True, capture_output=True).stdout  # fmt: skip
        with tempfile.TemporaryFile() as fh:
            fh.write(archive)
            fh.seek(0)
            with tarfile.open(fileobj=fh) as tar:
                tar.extractall(dest, filter="data")
    return dest / "src"


def child_figures(script: str, src: Path, args: list[str]) -> dict[str, float]:
    """Run ``script --child ARGS`` with ``src`` first on the path; its JSON figures."""
    env = dict(os.environ, PYTHONPATH=str(src))
    out = subprocess.run([sys.executable, script, "--child", *args], env=env, check=True,
                         capture_output=True, text=True).stdout  # fmt: skip
    return json.loads(out.strip().splitlines()[-1])


def compare(script: str, rev: str, args: list[str], rounds: int = 3) -> None:
    """Print each figure for this checkout and for ``rev``, medians over interleaved rounds."""
    new_src, old_src = ROOT / "src", revision_src(rev)
    new: list[dict[str, float]] = []
    old: list[dict[str, float]] = []
    for _ in range(rounds):
        new.append(child_figures(script, new_src, args))
        old.append(child_figures(script, old_src, args))
    print(f"before ({rev}) and after (this checkout), medians of {rounds} interleaved rounds:")
    for key in new[0]:
        a = statistics.median(r[key] for r in old)
        b = statistics.median(r[key] for r in new)
        print(f"  {key:40s} before {a:12.4g}  after {b:12.4g}  after/before {b / a:6.3f}")
