"""How stable is the main job's headline? The quick study over several seeds (populations).

For each seed, ``fabco-study --quick --seed S`` (skipped when ``OUTPUT_DIR/seedS`` already
holds a report), then, per task, whether FABCO with visuo-haptic feedback is above BCO at
the level of the subject: the mean over subjects of each policy's success fraction, strictly
greater (a tie is not "above"). Printed: one row per seed and task, and the fraction of seeds
that give the headline direction per task. The rule was fixed before any seed beyond 0 ran.

    python benchmarks/quick_study_stability.py --seeds 0 1 2 3 4
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from fabco_study.cli import main as study_main


def headline(results: dict) -> dict[str, tuple[float, float]]:
    """Per task: (FABCO visuo-haptic, BCO) mean subject-level success fractions."""
    rows = {}
    for task, figures in results["tasks"].items():
        success = figures["success"]
        rows[task] = (
            success["fabco-visuo-haptic"]["success"]["mean"],
            success["bco"]["success"]["mean"],
        )
    return rows


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--output-dir", type=Path, default=Path("outputs/quick_stability"))
    args = parser.parse_args(argv)
    above: dict[str, list[bool]] = {}
    print("| seed | task | FABCO visuo-haptic | BCO | above |")
    print("|---|---|---|---|---|")
    for seed in args.seeds:
        out = args.output_dir / f"seed{seed}"
        results_path = out / "report" / "results.json"
        if not results_path.is_file():
            code = study_main(
                ["--quick", "--seed", str(seed), "--output-dir", str(out), "--no-progress"]
            )
            if code != 0:
                raise SystemExit(f"fabco-study --quick --seed {seed} exited {code}")
        for task, (fabco, bco) in headline(json.loads(results_path.read_text())).items():
            above.setdefault(task, []).append(fabco > bco)
            print(
                f"| {seed} | {task} | {fabco:.0%} | {bco:.0%} | {'yes' if fabco > bco else 'no'} |"
            )
    for task, flags in above.items():
        print(f"{task}: headline direction in {sum(flags)} of {len(flags)} seeds")


if __name__ == "__main__":
    main()
