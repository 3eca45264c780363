"""Wall time of ``pincal demo`` as a whole process (start, imports, calibration, result folder, plots).

Runs ``python -m pincal demo --out TMP --force --quiet`` ``--runs`` times and prints each wall
time, the median and the minimum, with the machine's load average before and after (the
machine may be shared: quote the load with the figures). With ``--baseline DIR`` (a checkout of
another pincal version, e.g. ``git worktree add /tmp/base main``), it alternates a run of that
checkout (``PYTHONPATH=DIR``) with a run of this one, so that both see the same load, and
prints the ratio of the medians.

Usage: python scripts/benchmark_demo.py [--runs 7] [--baseline DIR]
"""

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent.parent


def run_demo(source: Path, out: Path) -> float:
    """One ``pincal demo`` process with ``source`` first on the path; its wall time [s]."""
    env = dict(os.environ, PYTHONPATH=str(source))
    argv = [sys.executable, "-m", "pincal", "demo", "--out", str(out), "--force", "--quiet"]
    start = time.perf_counter()
    subprocess.run(argv, env=env, check=True, stdout=subprocess.DEVNULL, cwd=out.parent)
    return time.perf_counter() - start


def main() -> None:
    """Time the runs and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=7, help="runs of each version (default: 7)")
    parser.add_argument("--baseline", type=Path, help="a pincal checkout to compare with (default: none)")
    args = parser.parse_args()
    versions = {"this checkout": HERE}
    if args.baseline is not None:
        versions = {"baseline": args.baseline.resolve(), **versions}
    load_before = os.getloadavg()
    times: dict[str, list[float]] = {name: [] for name in versions}
    with tempfile.TemporaryDirectory() as folder:
        for _ in range(args.runs):
            for name, source in versions.items():
                times[name].append(run_demo(source, Path(folder) / "demo"))
    load_after = os.getloadavg()
    print(f"pincal demo wall time [s], {args.runs} runs each, {os.cpu_count()} cores")
    print(f"load average (1, 5, 15 min): before {load_before[0]:.2f} {load_before[1]:.2f} {load_before[2]:.2f}, "
          f"after {load_after[0]:.2f} {load_after[1]:.2f} {load_after[2]:.2f}")  # fmt: skip
    for name, values in times.items():
        shown = " ".join(f"{v:.2f}" for v in values)
        print(f"  {name:14s} median {statistics.median(values):.2f}  min {min(values):.2f}  ({shown})")
    if args.baseline is not None:
        ratio = statistics.median(times["baseline"]) / statistics.median(times["this checkout"])
        print(f"  baseline / this checkout (medians): {ratio:.2f}x")


if __name__ == "__main__":
    main()
