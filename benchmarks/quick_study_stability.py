"""How stable is the study's headline? The quick study over several seeds (populations).

Runs ``fabco-study --quick --seeds …`` (each seed a quick study in ``OUTPUT_DIR/seed_<n>``;
finished seeds are reused) and prints, per seed and task, whether FABCO with visuo-haptic
feedback is above BCO at the level of the subject: the mean over subjects of each policy's
success fraction, strictly greater (a tie is not "above"), then the fraction of seeds that
give the headline direction per task. The rule is fixed a priori, the same for every seed. The
report across the seeds is ``OUTPUT_DIR/report/report.md``.

    python benchmarks/quick_study_stability.py --seeds 0 1 2 3 4
    # the policies on the retimed demonstrations' commands, with the direction of travel
    python benchmarks/quick_study_stability.py --seeds 0 1 2 3 4 --policy-history 3 \\
        --policy-labels commands --output-dir outputs/quick_stability_commands
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from fabco_pipelines.cli_support import add_config_arguments
from fabco_study.cli import main as study_main
from fabco_study.config import StudyConfig


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--output-dir", type=Path, default=Path("outputs/quick_stability"))
    add_config_arguments(parser, StudyConfig, only=("policy_history", "policy_labels"))
    args = parser.parse_args(argv)
    seeds = ",".join(map(str, args.seeds))
    policy = ["--policy-history", str(args.policy_history), "--policy-labels", args.policy_labels]
    code = study_main(
        ["--quick", "--seeds", seeds, "--output-dir", str(args.output_dir), "--no-progress"]
        + policy
    )
    if code != 0:
        raise SystemExit(f"fabco-study --quick --seeds {seeds} exited {code}")
    summary = json.loads((args.output_dir / "report" / "results.json").read_text())
    print("| seed | task | FABCO visuo-haptic | BCO | above |")
    print("|---|---|---|---|---|")
    for task, figures in summary["tasks"].items():
        fabco = figures["success"]["fabco-visuo-haptic"]["per_seed"]
        bco = figures["success"]["bco"]["per_seed"]
        for seed in map(str, args.seeds):
            above = "yes" if fabco[seed] > bco[seed] else "no"
            print(f"| {seed} | {task} | {fabco[seed]:.0%} | {bco[seed]:.0%} | {above} |")
    for task, figures in summary["tasks"].items():
        h = figures["headline"]
        print(f"{task}: headline direction in {h['seeds_above']} of {h['seeds']} seeds")


if __name__ == "__main__":
    main()
