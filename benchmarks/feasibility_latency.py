"""Feasibility estimation speed: online latency per pose and batch labelling throughput.

- Online: :class:`fabco_dynamics.online.OnlineFeasibility.update` on one pose at a time (as a
  motion-capture stream delivers them), single-threaded; p50/p99 over the poses. Target:
  p99 <= 0.5 ms (a 100 Hz mocap frame is 10 ms).
- Batch: :meth:`DynamicsModels.feasibility` over one long pose sequence, and
  :meth:`DynamicsModels.feasibility_many` over a dataset of many demonstrations (the task's
  scripted demonstrations, ``--demos``; the kinematic estimator's IK follows them all at
  once) (frames/s, torch using both cores). Target: >= 100k frames/s.

Uses trained models if given (``--models DIR``, e.g. ``outputs/dynamics/peg``); the network
sizes, not the weights, set the speed, so untrained models of ``--task`` shaped as
``train.py dynamics`` makes them (its IDM input and context; with
its estimator: ``kinematic`` for the v1 arm, whose targets are p99 <= 1 ms and >= 50k
frames/s on the dataset) are used otherwise. For the kinematic estimator the first pose of a
demonstration (the arm placed by IK from its home posture) is timed on its own. The load
average is printed with the figures (the machine's other work lengthens the wall-clock
tail; the CPU-time percentiles leave out the time the scheduler gives other processes).
Where the slow updates come from is shown by running the same stream ``--passes`` times
(:func:`repeated_latency`): if the same poses were slow in every pass the cost would be the
code's; if they are not, the pass was slowed down while they ran.

    uv run python benchmarks/feasibility_latency.py [--models DIR] [--poses 5000]
    uv run python benchmarks/feasibility_latency.py --task fabco/PegInsertionArm-v0 --frames 5000
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
import torch

import fabco_envs  # noqa: F401  (registers the env ids)
from fabco_demonstrators.scripted import scripted_demonstrations
from fabco_dynamics.models import DynamicsModels
from fabco_dynamics.online import OnlineFeasibility
from fabco_dynamics.training import DEFAULT_IDM_INPUT, DEFAULT_IDM_PAST, DEFAULT_IDM_TARGET
from fabco_envs.tasks import task_spec


def _poses(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    steps = rng.normal(0.0, [0.004] * 3 + [0.01] * 3, (n, 6))
    poses = np.cumsum(steps, axis=0)
    poses[:, :3] = 0.1 * np.tanh(poses[:, :3]) + [0.0, 0.0, 0.1]
    poses[:, 3:] = 0.3 * np.tanh(poses[:, 3:])  # orientations the arm reaches, too
    return poses


def untrained_models(task: str) -> DynamicsModels:
    """Untrained models of ``task`` shaped as ``train.py dynamics`` makes them by default
    (the IDM's input, context and target, the task's estimator)."""
    return DynamicsModels(
        task,
        estimator=task_spec(task).estimator,
        idm_input=DEFAULT_IDM_INPUT,
        idm_past=DEFAULT_IDM_PAST,
        idm_target=DEFAULT_IDM_TARGET,
    ).eval()


def first_pose_latency(models: DynamicsModels, n: int = 50) -> float:
    """Median ms of the first ``update`` of a demonstration (after ``reset``)."""
    estimator = OnlineFeasibility(models)
    times = np.empty(n)
    for i, pose in enumerate(_poses(n, seed=1)):
        estimator.reset()
        start = time.perf_counter()
        estimator.update(pose)
        times[i] = time.perf_counter() - start
    return float(np.median(times) * 1e3)


def _timed_pass(estimator: OnlineFeasibility, poses: np.ndarray, warmup: int = 200):
    """One demonstration's worth of ``update`` calls after ``reset``: the seconds of each of
    ``poses[warmup:]``, in wall-clock and in the process's CPU time (two arrays)."""
    estimator.reset()
    for pose in poses[:warmup]:
        estimator.update(pose)
    wall, cpu = np.empty(len(poses) - warmup), np.empty(len(poses) - warmup)
    for i, pose in enumerate(poses[warmup:]):
        start, start_cpu = time.perf_counter(), time.process_time()
        estimator.update(pose)
        wall[i] = time.perf_counter() - start
        cpu[i] = time.process_time() - start_cpu
    return wall, cpu


def online_latency(models: DynamicsModels, n: int) -> tuple[float, float, float, float]:
    """(p50, p99) in ms of one ``update`` call in wall-clock time, then in the process's CPU
    time (which leaves out the time a loaded machine's scheduler gives other processes)."""
    torch.set_num_threads(1)
    times, cpu = _timed_pass(OnlineFeasibility(models), _poses(n + 200))
    return tuple(float(np.percentile(x, q) * 1e3) for x in (times, cpu) for q in (50, 99))


def repeated_latency(
    models: DynamicsModels, n: int, passes: int = 3
) -> tuple[list[float], float, float]:
    """Where the slow updates come from: the same stream of ``n`` poses, ``passes`` times.

    Returns the p99 (ms) of each pass, the p99 over poses of each pose's fastest pass (the
    code's own cost per pose, with what slowed one pass down left out) and the share of the
    first pass's slowest 1 % that are among the second's too (1 if some poses are slow in
    themselves, about 0.01 if the machine, not the pose, made them slow)."""
    torch.set_num_threads(1)
    estimator, poses = OnlineFeasibility(models), _poses(n + 200)
    times = np.array([_timed_pass(estimator, poses)[0] for _ in range(passes)])
    per_pass = [float(np.percentile(t, 99) * 1e3) for t in times]
    fastest = float(np.percentile(times.min(axis=0), 99) * 1e3)
    slow = times[:2] > np.percentile(times[:2], 99, axis=1, keepdims=True)
    shared = float((slow[0] & slow[1]).sum() / max(slow[0].sum(), 1)) if passes > 1 else 1.0
    return per_pass, fastest, shared


def _best_seconds(run, repeats: int) -> float:
    """Shortest wall time (s) of ``repeats`` calls of ``run()``."""
    best = np.inf
    for _ in range(repeats):
        start = time.perf_counter()
        run()
        best = min(best, time.perf_counter() - start)
    return best


def batch_throughput(models: DynamicsModels, frames: int, repeats: int = 3) -> float:
    """Best frames/s of ``feasibility`` over a sequence of ``frames`` poses."""
    torch.set_num_threads(2)
    poses = _poses(frames)
    models.feasibility(poses[:1000])
    return frames / _best_seconds(lambda: models.feasibility(poses), repeats)


def dataset_throughput(models: DynamicsModels, demos: int, repeats: int = 3) -> tuple[float, int]:
    """Best frames/s of ``feasibility_many`` over ``demos`` scripted demonstrations of the
    models' task, and their frame count."""
    torch.set_num_threads(2)
    dataset = scripted_demonstrations(models.task, demos, seed=0, fps=models.fps)
    frames = sum(len(d) for d in dataset)
    models.feasibility_many(dataset[:10])
    return frames / _best_seconds(lambda: models.feasibility_many(dataset), repeats), frames


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", help="a folder of trained dynamics models")
    parser.add_argument("--task", default="fabco/PegInsertion-v0", help="without --models")
    parser.add_argument("--poses", type=int, default=5000, help="online poses to time")
    parser.add_argument("--frames", type=int, default=200_000, help="batch sequence length")
    parser.add_argument("--demos", type=int, default=200, help="demonstrations in the dataset")
    parser.add_argument(
        "--passes",
        type=int,
        default=3,
        help="passes of the online stream for the slow-update diagnostic (1: none)",
    )
    args = parser.parse_args()
    for name in ("poses", "frames", "demos", "passes"):
        if getattr(args, name) < 1:
            parser.error(f"--{name} must be at least 1, got {getattr(args, name)}")
    if args.models:
        models = DynamicsModels.from_pretrained(args.models)
    else:
        models = untrained_models(args.task)
    arm = models.kinematics is not None
    p50, p99, cpu50, cpu99 = online_latency(models, args.poses)
    rate = batch_throughput(models, args.frames)
    dataset_rate, dataset_frames = dataset_throughput(models, args.demos)
    load = " / ".join(f"{x:.2f}" for x in os.getloadavg())
    print(f"{models.task}, estimator {models.estimator}; load average (1/5/15 min) {load}")
    print(f"{'benchmark':32s} {'figure':>16s} {'target':>12s}")
    print(f"{'online update p50':32s} {p50:13.3f} ms {'':>12s}")
    print(f"{'online update p99':32s} {p99:13.3f} ms {'<= 1 ms' if arm else '<= 0.5 ms':>12s}")
    print(f"{'online update p50 / p99, CPU time':32s} {cpu50:6.3f} / {cpu99:.3f} ms")
    if args.passes > 1:
        per_pass, fastest, shared = repeated_latency(models, args.poses, args.passes)
        print(
            f"{'online p99 of ' + str(args.passes) + ' passes':32s} "
            f"{' / '.join(f'{x:.3f}' for x in per_pass)} ms"
        )
        print(f"{'  p99 of each pose fastest pass':32s} {fastest:13.3f} ms")
        print(f"{'  slowest 1 % shared by 2 passes':32s} {100 * shared:12.0f} %")
    if arm:
        first = first_pose_latency(models)
        print(f"{'online first pose (placing) p50':32s} {first:13.3f} ms {'':>12s}")
    print(
        f"{'batch labelling, one sequence':32s} {rate:10,.0f} fr/s {'' if arm else '>= 100k':>12s}"
    )
    name = f"batch, {args.demos} demos ({dataset_frames} fr)"
    print(f"{name:32s} {dataset_rate:10,.0f} fr/s {'>= 50k' if arm else '>= 100k':>12s}")


if __name__ == "__main__":
    main()
