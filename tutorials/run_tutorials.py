"""Runs every tutorial headless, each in its own subprocess, and reports pass/fail and time.

Each tutorial ``tutorials/NN_name.py`` writes its figures to ``<out>/NN_name/``; the directory
and the horizon reach it through the environment (``MM_DRAKE_TUTORIAL_OUT``,
``MM_DRAKE_TUTORIAL_SHORT=1`` with ``--short``), with ``MPLBACKEND=Agg`` so no window opens.
Exits non-zero when any tutorial fails.

Run: ``.venv/bin/python tutorials/run_tutorials.py --out out/tutorials [--short] [names...]``
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

TUTORIAL_DIR = Path(__file__).resolve().parent
OUT_VARIABLE = "MM_DRAKE_TUTORIAL_OUT"
SHORT_VARIABLE = "MM_DRAKE_TUTORIAL_SHORT"


def tutorials() -> list[Path]:
    """The tutorial scripts, in order (files named NN_*.py)."""
    return sorted(p for p in TUTORIAL_DIR.glob("[0-9][0-9]_*.py"))


def tutorial_env(out_dir: Path, short: bool) -> dict[str, str]:
    """The environment a tutorial runs in: output directory, horizon, headless matplotlib."""
    env = dict(os.environ)
    env[OUT_VARIABLE] = str(out_dir)
    env[SHORT_VARIABLE] = "1" if short else "0"
    env["MPLBACKEND"] = "Agg"
    return env


def run_one(script: Path, out_root: Path, short: bool) -> tuple[bool, float, str]:
    """Runs one tutorial; returns (passed, wall time in s, its combined output)."""
    out_dir = out_root / script.stem
    start = time.perf_counter()
    result = subprocess.run(
        [sys.executable, str(script)],
        env=tutorial_env(out_dir, short),
        capture_output=True,
        text=True,
        check=False,
    )
    return result.returncode == 0, time.perf_counter() - start, result.stdout + result.stderr


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/tutorials"), help="output root")
    parser.add_argument("--short", action="store_true", help="short horizons (as the tests)")
    parser.add_argument("names", nargs="*", help="tutorials to run (file stems; default all)")
    args = parser.parse_args(argv)
    scripts = tutorials()
    if args.names:
        known = {p.stem: p for p in scripts}
        unknown = [name for name in args.names if name not in known]
        if unknown:
            parser.error(f"unknown tutorial(s) {unknown}: choose from {sorted(known)}")
        scripts = [known[name] for name in args.names]
    failures = []
    for script in scripts:
        passed, wall, output = run_one(script, args.out, args.short)
        print(f"{'PASS' if passed else 'FAIL'}  {script.stem:<28} {wall:6.1f} s", flush=True)
        if not passed:
            failures.append(script.stem)
            print(output[-4000:], file=sys.stderr)
    print(f"{len(scripts) - len(failures)}/{len(scripts)} tutorials passed; figures in {args.out}")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
