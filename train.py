"""Train FABCO models: ``python train.py dynamics ...`` / ``python train.py policy ...``.

A thin script over :mod:`fabco_pipelines.train_cli` (installed as ``fabco-train``).
"""

from fabco_pipelines.train_cli import main

if __name__ == "__main__":
    raise SystemExit(main())
