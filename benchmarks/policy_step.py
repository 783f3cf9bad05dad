"""Per-step latency of ``ChunkingPolicy.select_action`` and the default training time.

Run: ``.venv/bin/python benchmarks/policy_step.py [--calls 5000] [--threads 1]``

Latency: one control step = a new chunk from the network plus temporal ensembling, timed per
call with ``time.perf_counter`` after a warm-up. Training: ``train_policy`` with its default
settings on 30 synthetic demonstrations of 200 steps (smooth reaches towards a goal, with
feasibility dips turned into weights by :func:`fabco_feasibility.scores.training_weights`).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from fabco_feasibility.scores import training_weights
from fabco_policies.policy import ChunkingPolicy
from fabco_policies.training import train_policy

DT = 0.05  # s, 20 Hz


def synthetic_demos(n: int, T: int, seed: int = 0) -> list[dict[str, np.ndarray]]:
    """n demonstrations of T steps: poses (T, 6) m/rad, twists (T, 6) m/s, rad/s, weights (T,)."""
    rng = np.random.default_rng(seed)
    goal = np.array([0.3, 0.0, 0.1, 0.0, 0.0, 0.5])
    demos = []
    for _ in range(n):
        states, actions = np.empty((T, 6)), np.empty((T, 6))
        states[0] = goal + rng.normal(scale=[0.15, 0.1, 0.05, 0.1, 0.1, 0.5])
        gain = rng.uniform(1.0, 2.0)
        for t in range(T):
            actions[t] = np.clip(gain * (goal - states[t]), -0.25, 0.25)
            if t + 1 < T:
                states[t + 1] = states[t] + DT * actions[t]
        f_t = np.clip(rng.normal(0.9, 0.1, size=T), 0.0, 1.0)
        demos.append({"states": states, "actions": actions, "weights": training_weights(f_t)})
    return demos


def step_latency(calls: int, warmup: int = 500) -> np.ndarray:
    """Seconds per ``select_action`` call (calls,) for a default policy."""
    policy = ChunkingPolicy().eval()
    states = np.random.default_rng(0).normal(scale=0.1, size=(calls + warmup, 6))
    policy.reset()
    for s in states[:warmup]:
        policy.select_action(s)
    times = np.empty(calls)
    for i, s in enumerate(states[warmup:]):
        start = time.perf_counter()
        policy.select_action(s)
        times[i] = time.perf_counter() - start
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=5000)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--skip-training", action="store_true")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)

    times_ms = step_latency(args.calls) * 1e3
    rows = [
        ("select_action p50", f"{np.percentile(times_ms, 50):.3f} ms"),
        ("select_action p99", f"{np.percentile(times_ms, 99):.3f} ms"),
        ("select_action max", f"{times_ms.max():.3f} ms"),
    ]
    if not args.skip_training:
        demos = synthetic_demos(30, 200)
        start = time.perf_counter()
        _, history = train_policy(demos, progress=False)
        elapsed = time.perf_counter() - start
        rows += [
            ("train_policy (30 x 200 steps)", f"{elapsed:.1f} s"),
            ("  epochs / final loss", f"{len(history['loss'])} / {history['loss'][-1]:.4f}"),
            (
                "  samples / weighted steps",
                f"{history['n_samples']} / {history['n_weighted_steps']}",
            ),
        ]
    print(f"torch {torch.__version__}, {args.threads} thread(s), {args.calls} calls")
    width = max(len(name) for name, _ in rows)
    for name, value in rows:
        print(f"{name:<{width}}  {value:>14}")


if __name__ == "__main__":
    main()
