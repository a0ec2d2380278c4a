"""Wall time of a whole pilot of the car study: 20 training and 10 test participants by default.

    .venv/bin/python bench/pilot.py [--study studies/car] [--participants 20] [--test-participants 10]
                                    [--repeats 1] [--search-seconds 60] [--sweep 5,10,20] [--json]

Each repeat is a fresh pilot (own server, own SQLite database, the same seed), so the figures
include everything a researcher waits for: starting the server, the crowds over HTTP, retraining,
generation on every test problem, publishing and the report. Printed: per stage the median
seconds over the repeats, and the total against the 5-minute goal. With `--sweep`, a power-curve
sweep instead (one pilot per count), its plot written to `bench-pilot/sweep.svg`.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from app.pilot.run import PilotConfig, run_pilot  # noqa: E402
from app.pilot.sweep import run_sweep  # noqa: E402

GOAL_SECONDS = 300


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--study", type=Path, default=ROOT / "studies" / "car")
    parser.add_argument("--participants", type=int, default=20)
    parser.add_argument("--test-participants", type=int, default=10)
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--search-seconds", type=float, default=60.0)
    parser.add_argument("--sweep", default=None, help="participant counts, e.g. 5,10,20")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    if args.sweep:
        out = ROOT / "bench-pilot"
        data = run_sweep(PilotConfig(study=args.study, test_participants=args.test_participants, out=out),
                         [int(n) for n in args.sweep.split(",")], search_seconds=args.search_seconds)
        print(json.dumps(data, indent=2) if args.json else
              "\n".join(f"N={r['participants']:>3} seed={r['seed']}: questions {r['question_recovery']}, "
                        f"held-out R^2 {r['heldout_r2']}, score gap {r['score_gap']}, {r['seconds']:.0f} s"
                        for r in data["runs"]) + f"\nplot: {out / 'sweep.svg'}")
        return
    runs = []
    for _ in range(args.repeats):
        with tempfile.TemporaryDirectory(prefix="explicable-pilot-") as folder:
            report = run_pilot(PilotConfig(study=args.study, participants=args.participants,
                                           test_participants=args.test_participants, out=Path(folder)),
                               search_seconds=args.search_seconds)
            runs.append(report["seconds"])
    stages = list(runs[0])
    medians = {stage: statistics.median(r[stage] for r in runs) for stage in stages}
    if args.json:
        print(json.dumps({"repeats": args.repeats, "median_seconds": medians, "goal_seconds": GOAL_SECONDS}))
        return
    print(f"pilot of {args.study.name}: {args.participants} + {args.test_participants} participants, "
          f"median of {args.repeats}")
    for stage, seconds in medians.items():
        print(f"  {stage:<12} {seconds:8.1f} s")
    verdict = "met" if medians["total"] < GOAL_SECONDS else "NOT met"
    print(f"goal: under {GOAL_SECONDS} s in all: {verdict} ({medians['total'] / GOAL_SECONDS:.2f} of it)")


if __name__ == "__main__":
    main()
