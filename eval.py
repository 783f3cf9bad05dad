"""Evaluate a trained FABCO policy on the simulated robot: ``python eval.py --policy ...``.

A thin script over :mod:`fabco_pipelines.eval_cli` (installed as ``fabco-eval``).
"""

from fabco_pipelines.eval_cli import main

if __name__ == "__main__":
    raise SystemExit(main())
