"""Held-out evaluation sets for the arm (v1), and the figures of an estimator on them.

Every set is built here from held-out robot episodes (never from the training data); each
step ``t`` (the transition ``p_t -> p_{t+1}``) is labelled feasible or infeasible by
construction, from ground truth that does not use the estimator's warm-started IK:

- ``feasible``: the poses the arm executed (all steps feasible, but for the last: the
  estimator scores it as a stop, which the arm, still moving when its episode ends, never
  made; it is left out, as are the steps to a pose past the task workspace, which the arm's
  robot data overshoot and the task forbids);
- ``overspeed_2x``: each executed path re-timed to twice the linear speed limit (all steps);
- ``past_reach_50mm``: from a random step, a detour along the horizontal direction away from
  the arm's base (a minimum-jerk move at a feasible 0.1 m/s peak) to 50 mm past the arm's
  reach there, a 0.5 s hold and back; the reach along that ray is found by bisection with a
  multi-start IK (:func:`reachable`: the home posture and four fixed random configurations,
  300 iterations each, joint ranges enforced). Infeasible: the steps to a pose past it;
- ``unreachable_orientation``: at a step whose position lies inside the task box, the tool
  turns (0.6 rad/s peak, a feasible pace) to an orientation the multi-start IK cannot reach
  there, holds 0.5 s and turns back. Infeasible: the steps past the orientation (bisection
  on the turn) where it stops being reachable;
- ``singular_fast``: a motion of its own (the arm placed at its start from the home posture,
  as the env's reset places it) from such a pose: the tool moves slowly (0.05 m/s) out along
  the ray to 40 mm inside the arm's reach, then twice fast (0.24 m/s peak, under the 0.25
  m/s Cartesian limit, so no Cartesian prior objects) to 1 mm inside it and back: the arm
  stretches towards its elbow singularity, where the joint speeds this needs grow without
  bound. Infeasible: the steps for which the arm's own controller, where the simulated arm
  is when it tracks the motion, needs joints faster than their speed limits by more than
  20 % (:func:`controller_joint_rates`; see the note below);
- ``joint_limit``: a motion of its own from the peg-down pose at such a step's position (the
  arm placed there from the home posture): the tool spins about
  the vertical at 0.8 rad/s (a feasible pace) towards joint 7's nearer range end until 0.3
  rad past it, holds and spins back. With the peg down the spin is joint 7's motion alone,
  so the joint angle the motion needs is known exactly; infeasible: the steps that need it
  past its range (less the controller's 0.01 rad margin). The env's controller lets the
  other joints take over once joint 7 is at its range's end, and often the arm follows the
  spin all the same: each motion is executed in the env
  (:func:`fabco_dynamics.executed_motions.execute`) and kept only where the arm did not
  follow it.

Note on the ``singular_fast`` labels: they come from the arm's controller
(:class:`fabco_envs.arm.ArmController`, the mink QP of the v1 envs) at the configurations the
arm takes, not from an IK of the evaluation's own. The motion is tracked in the task's v1 env
(robot mode, placed at its start from the home posture as the env's reset does, the
:class:`fabco_envs.tracking.TrackingPolicy` of the robot data); at each step the controller,
at the simulated arm's configuration then, solves for the joint velocities of the
demonstrated step ``p_t -> p_{t+1}`` without the QP's limits (``joint_velocities(...,
with_limits=False)``, what libfranka's joint-velocity check of the abort mode judges), and the
step is infeasible when one of them exceeds its joint's speed limit by more than
:data:`fabco_feasibility.arm_kinematics.ARM_SLACK` (20 %: the servos' own overshoot).
The labels do not come from a converged multi-step IK per pose: one that lets other joints
take over at a range end can sit, on the circle, in a stretched, near-singular branch the
arm does not take, and would label slow steps the arm follows as infeasible.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from fabco_dynamics.executed_motions import CandidateMotion, execute_all
from fabco_dynamics.held_out import auroc, overspeed_replay, step_summary
from fabco_dynamics.models import DynamicsModels
from fabco_envs.robot import RobotLimits
from fabco_envs.robot_episodes import RobotEpisode, make_robot_env
from fabco_envs.tasks import TaskSpec, task_spec
from fabco_envs.tracking import ReferenceTrajectory, TrackingPolicy, minimum_jerk
from fabco_envs.workspace import workspace_excess
from fabco_feasibility.arm_kinematics import ArmKinematics
from fabco_feasibility.arm_scores import ARM_SLACK, REACH_TOLERANCE, pose_twists, velocity_scale
from fabco_feasibility.scores import DEFAULT_KAPPA, DEFAULT_TAU, wrap_angle

PAST_REACH = 0.05
"""How far (m) the ``past_reach_50mm`` detour goes past the arm's reach."""
ARM_SETS = (
    "feasible",
    "overspeed_2x",
    "past_reach_50mm",
    "unreachable_orientation",
    "singular_fast",
    "joint_limit",
)
MULTISTART = 4
"""Random configurations (besides the home posture) the ground-truth IK starts from."""
GROUND_TRUTH_ITERATIONS = 300


@dataclass(frozen=True)
class LabelledMotion:
    """A test motion: ``poses`` (T, 6) and ``infeasible`` (T,) bool per step t
    (the transition ``p_t -> p_{t+1}``); ``unlabelled`` (T,) bool, if given: steps without a
    ground truth, left out of the figures."""

    poses: np.ndarray
    infeasible: np.ndarray
    unlabelled: np.ndarray | None = None


def _starts(kinematics: ArmKinematics, seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    low, high = kinematics.joint_range.T
    return [kinematics.home, *(rng.uniform(low, high) for _ in range(MULTISTART))]


def reachable(kinematics: ArmKinematics, pose: np.ndarray, starts: Sequence[np.ndarray]) -> bool:
    """Whether the IK reaches ``pose`` (6,) within 1 mm / 0.01 rad from any of ``starts``
    (all solved at once, :meth:`ArmKinematics.solve_many`)."""
    residual = kinematics.solve_many(
        np.repeat(np.asarray(pose, dtype=float)[None], len(starts), axis=0),
        np.asarray(starts, dtype=float),
        GROUND_TRUTH_ITERATIONS,
    )[1]
    within = (np.abs(residual[:, :3]).max(axis=1) <= REACH_TOLERANCE[0]) & (
        np.abs(residual[:, 3:]).max(axis=1) <= REACH_TOLERANCE[1]
    )
    return bool(within.any())


def _bisect(inside: Any, high: float, tolerance: float) -> float:
    """Largest ``s`` in [0, high] with ``inside(s)`` (``inside(0)`` assumed true, monotone)."""
    if inside(high):
        return high
    low = 0.0
    while high - low > tolerance:
        mid = 0.5 * (low + high)
        low, high = (mid, high) if inside(mid) else (low, mid)
    return low


def _move(a: np.ndarray, b: np.ndarray, peak: float, dt: float, angular: bool) -> np.ndarray:
    """Minimum-jerk move (N, 6) from pose ``a`` to ``b`` (excluding ``a``) with peak linear
    (m/s) or angular (rad/s) speed ``peak``; orientations slerped."""
    ra, rb = Rotation.from_euler("xyz", [a[3:], b[3:]])
    distance = (
        float(np.linalg.norm((rb * ra.inv()).as_rotvec()))
        if angular
        else float(np.linalg.norm(b[:3] - a[:3]))
    )
    steps = max(2, int(np.ceil(1.875 * distance / (peak * dt))))
    s = minimum_jerk(np.linspace(0.0, 1.0, steps + 1)[1:])
    slerp = Slerp([0.0, 1.0], Rotation.from_euler("xyz", [a[3:], b[3:]]))
    return np.column_stack([a[:3] + s[:, None] * (b[:3] - a[:3]), slerp(s).as_euler("xyz")])


def _hold(pose: np.ndarray, seconds: float, dt: float) -> np.ndarray:
    return np.repeat(pose[None], max(1, round(seconds / dt)), axis=0)


def _outward(kinematics: ArmKinematics, position: np.ndarray) -> np.ndarray:
    """Horizontal unit vector from the arm's shoulder towards ``position``."""
    direction = np.array([*(position[:2] - kinematics.shoulder[:2]), 0.0])
    return direction / max(float(np.linalg.norm(direction)), 1e-9)


def _start_inside(episode: np.ndarray, rng: np.random.Generator, spec: TaskSpec) -> int | None:
    """A random step of ``episode`` (T, 6) whose position lies inside the task workspace, or
    None when none does."""
    low, high = spec.workspace
    inside = np.flatnonzero(np.all((episode[:, :3] >= low) & (episode[:, :3] <= high), axis=1))
    return None if inside.size == 0 else int(rng.choice(inside))


def _next_mask(values: np.ndarray) -> np.ndarray:
    """Label step t by its next pose (the last step's next pose is itself)."""
    return np.concatenate([values[1:], values[-1:]])


def past_reach_motion(
    kinematics: ArmKinematics, episode: np.ndarray, rng: np.random.Generator, dt: float
) -> LabelledMotion:
    """The ``past_reach_50mm`` motion of one episode's poses (module docstring)."""
    starts = _starts(kinematics)
    start = int(rng.integers(len(episode)))
    origin = episode[start]
    direction = _outward(kinematics, origin[:3])

    def at(s: float) -> np.ndarray:
        return np.concatenate([origin[:3] + s * direction, origin[3:]])

    boundary = _bisect(lambda s: reachable(kinematics, at(s), starts), 1.5, 1e-3)
    out = _move(origin, at(boundary + PAST_REACH), 0.1, dt, angular=False)
    detour = np.vstack([out, _hold(out[-1], 0.5, dt), out[::-1][1:], origin[None]])
    poses = np.vstack([episode[: start + 1], detour, episode[start + 1 :]])
    along = (poses[:, :3] - origin[:3]) @ direction
    past = np.zeros(len(poses), dtype=bool)
    span = slice(start + 1, start + 1 + len(detour))
    past[span] = along[span] > boundary + REACH_TOLERANCE[0]
    return LabelledMotion(poses, _next_mask(past))


def orientation_motion(
    kinematics: ArmKinematics,
    episode: np.ndarray,
    rng: np.random.Generator,
    dt: float,
    spec: TaskSpec,
    tries: int = 12,
) -> LabelledMotion | None:
    """The ``unreachable_orientation`` motion of one episode (module docstring), or None if
    no unreachable orientation was found in ``tries`` draws."""
    starts = _starts(kinematics)
    start = _start_inside(episode, rng, spec)
    if start is None:
        return None
    origin = episode[start]
    rotation = Rotation.from_euler("xyz", origin[3:])
    for _ in range(tries):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        target_rot = Rotation.from_rotvec(rng.uniform(1.2, 2.6) * axis) * rotation
        target = np.concatenate([origin[:3], target_rot.as_euler("xyz")])
        if not reachable(kinematics, target, starts):
            break
    else:
        return None
    slerp = Slerp([0.0, 1.0], Rotation.concatenate([rotation, target_rot]))

    def at(s: float) -> np.ndarray:
        return np.concatenate([origin[:3], slerp(s).as_euler("xyz")])

    boundary = _bisect(lambda s: reachable(kinematics, at(s), starts), 1.0, 0.01)
    turn = _move(origin, target, 0.6, dt, angular=True)
    detour = np.vstack([turn, _hold(turn[-1], 0.5, dt), turn[::-1][1:], origin[None]])
    poses = np.vstack([episode[: start + 1], detour, episode[start + 1 :]])
    angle = np.linalg.norm((target_rot * rotation.inv()).as_rotvec())
    turned = np.linalg.norm(
        (Rotation.from_euler("xyz", poses[:, 3:]) * rotation.inv()).as_rotvec(), axis=1
    )
    past = np.zeros(len(poses), dtype=bool)
    span = slice(start + 1, start + 1 + len(detour))
    past[span] = turned[span] > boundary * angle + REACH_TOLERANCE[1]
    return LabelledMotion(poses, _next_mask(past))


def singular_motion(
    kinematics: ArmKinematics,
    episode: np.ndarray,
    rng: np.random.Generator,
    dt: float,
    spec: TaskSpec,
) -> LabelledMotion | None:
    """The ``singular_fast`` motion of one episode (module docstring), or None when the
    reach along the ray is under 40 mm away."""
    starts = _starts(kinematics)
    start = _start_inside(episode, rng, spec)
    if start is None:
        return None
    origin = episode[start]
    direction = _outward(kinematics, origin[:3])

    def at(s: float) -> np.ndarray:
        return np.concatenate([origin[:3] + s * direction, origin[3:]])

    boundary = _bisect(lambda s: reachable(kinematics, at(s), starts), 1.5, 1e-3)
    if boundary < 0.05:
        return None
    near, edge = at(boundary - 0.04), at(boundary - 0.001)
    approach = _move(origin, near, 0.05, dt, angular=False)
    fast_out = _move(near, edge, 0.24, dt, angular=False)
    fast_in = _move(edge, near, 0.24, dt, angular=False)
    poses = np.vstack(
        [
            _hold(origin, 0.25, dt),
            approach,
            fast_out,
            fast_in,
            fast_out,
            fast_in,
            approach[::-1][1:],
            _hold(origin, 0.25, dt),
        ]
    )
    rates = controller_joint_rates(spec, poses, dt)
    caps = np.repeat(kinematics.max_velocity[None], len(poses), axis=0)
    return LabelledMotion(poses, velocity_scale(rates, caps, ARM_SLACK) < 1.0)


def controller_joint_rates(task: TaskSpec | str, poses: np.ndarray, dt: float) -> np.ndarray:
    """The joint velocities (T, 7) (rad/s) the arm's controller needs for each demonstrated
    step ``p_t -> p_{t+1}`` of ``poses`` (T, 6) (at rest after the last), at the
    configuration the simulated arm is in at step t while it tracks the poses in ``task``'s
    v1 env: :meth:`fabco_envs.arm.ArmController.joint_velocities` of the demonstrated twist
    without the QP's limits (the module docstring's note)."""
    env = make_robot_env(task)
    base = env.unwrapped
    obs, _ = env.reset(seed=0, options={"initial_pose": poses[0]})
    policy = TrackingPolicy(ReferenceTrajectory(np.arange(len(poses)) * dt, poses), dt=dt)
    twists = pose_twists(poses, dt)
    dof = base.controller.dof_adr
    rates = np.empty((len(poses), 7))
    space = env.action_space
    for t in range(len(poses)):
        base.controller.update(base.data.qpos)
        rates[t] = base.controller.joint_velocities(twists[t], with_limits=False)[dof]
        action = np.clip(policy(np.asarray(obs, dtype=float)), space.low, space.high)
        obs, *_ = env.step(action.astype(np.float32))
    env.close()
    return rates


def joint_limit_motion(
    kinematics: ArmKinematics,
    episode: np.ndarray,
    rng: np.random.Generator,
    dt: float,
    spec: TaskSpec,
) -> LabelledMotion | None:
    """The ``joint_limit`` motion of one episode (module docstring), or None when the
    peg-down pose there is out of reach."""
    start = _start_inside(episode, rng, spec)
    if start is None:
        return None
    origin = episode[start]
    down = np.concatenate([origin[:3], [0.0, 0.0, origin[5]]])
    q, residual = kinematics.solve(down, kinematics.home)
    if np.abs(residual[:3]).max() > REACH_TOLERANCE[0] or np.abs(residual[3:]).max() > 0.01:
        return None
    # d(tool yaw)/d(q7): joint 7's axis is the peg's, vertical with the peg down.
    gain = float(kinematics.jacobian()[5, 6])
    low, high = kinematics.joint_range[6] + np.array([1, -1]) * kinematics.limits.joint_margin
    # Spin towards the nearer end, to 0.3 rad past it.
    q7 = q[6]
    end = high if high - q7 < q7 - low else low
    spin = (end - q7 + np.sign(end - q7) * 0.3) * gain
    steps = max(2, int(np.ceil(1.875 * abs(spin) / (0.8 * dt))))
    yaw = down[5] + spin * minimum_jerk(np.linspace(0.0, 1.0, steps + 1)[1:])
    spin_out = np.column_stack([np.repeat(down[None, :5], steps, 0), wrap_angle(yaw)])
    rest = round(0.25 / dt)
    needed = np.concatenate(
        [
            np.full(rest, q7),
            q7 + (yaw - down[5]) / gain,
            np.full(2 * rest, q7 + spin / gain),
            q7 + (yaw[::-1][1:] - down[5]) / gain,
            np.full(rest + 1, q7),
        ]
    )
    poses = np.vstack(
        [
            _hold(down, 0.25, dt),
            spin_out,
            _hold(spin_out[-1], 0.5, dt),
            spin_out[::-1][1:],
            _hold(down, 0.25 + dt, dt),
        ]
    )
    return LabelledMotion(poses, _next_mask((needed < low) | (needed > high)))


def arm_evaluation_sets(
    task: TaskSpec | str, episodes: Sequence[RobotEpisode], seed: int = 0
) -> dict[str, list[LabelledMotion]]:
    """The six held-out sets of :data:`ARM_SETS` from robot ``episodes`` of the v1 ``task``
    (module docstring); seeded: same episodes and seed, same sets."""
    spec = task_spec(task)
    kinematics = ArmKinematics(spec)
    dt = 1.0 / spec.fps
    speed = RobotLimits().max_linear_speed
    rng = np.random.default_rng(seed)
    sets: dict[str, list[LabelledMotion]] = {name: [] for name in ARM_SETS}
    for episode in episodes:
        poses = np.asarray(episode.poses, dtype=float)
        # The estimator scores the last step as a stop (at rest after the last pose); a robot
        # episode ends while the arm still moves, so that stop was never executed. Steps to a
        # pose past the workspace are the arm's, but the task forbids them: no ground truth.
        outside = np.any(workspace_excess(poses[:, :3], *spec.workspace) > 0, axis=1)
        sets["feasible"].append(
            LabelledMotion(
                poses,
                np.zeros(len(poses), dtype=bool),
                (np.arange(len(poses)) == len(poses) - 1) | _next_mask(outside),
            )
        )
        replay = overspeed_replay(poses, 2 * speed, dt)
        if len(replay) >= 2:
            sets["overspeed_2x"].append(LabelledMotion(replay, np.ones(len(replay), dtype=bool)))
        sets["past_reach_50mm"].append(past_reach_motion(kinematics, poses, rng, dt))
        for name, build in (
            ("unreachable_orientation", orientation_motion),
            ("singular_fast", singular_motion),
            ("joint_limit", joint_limit_motion),
        ):
            motion = build(kinematics, poses, rng, dt, spec)
            if motion is not None and motion.infeasible.any():
                sets[name].append(motion)
    # The env's controller lets the other joints take over where joint 7 reaches its range's
    # end: a spin the arm follows there has no infeasible step (the env decides).
    verdicts = execute_all(
        spec, [CandidateMotion("joint_limit", m.poses) for m in sets["joint_limit"]]
    )
    sets["joint_limit"] = [
        m for m, v in zip(sets["joint_limit"], verdicts, strict=True) if v is None or not v.followed
    ]
    return sets


def evaluate_arm_feasibility(
    models: DynamicsModels,
    sets: dict[str, list[LabelledMotion]],
    kappa: float = DEFAULT_KAPPA,
    tau: float = DEFAULT_TAU,
) -> dict[str, Any]:
    """Median f_t, weight-1 and vibration shares per set (on its labelled steps: all steps
    of ``feasible``, the infeasible ones of the others) and the AUROC of each infeasible set
    against ``feasible``; ``auroc_all`` pools every infeasible set."""
    scored: dict[str, np.ndarray] = {}
    for name, motions in sets.items():
        values = [result.f_t for result in models.feasibility_many([m.poses for m in motions])]
        keep = [
            (~m.infeasible if name == "feasible" else m.infeasible)
            & (True if m.unlabelled is None else ~m.unlabelled)
            for m in motions
        ]
        scored[name] = (
            np.concatenate([v[k] for v, k in zip(values, keep, strict=True)])
            if values
            else np.zeros(0)
        )
    feasible = scored["feasible"]
    figures: dict[str, Any] = {}
    for name, f_t in scored.items():
        entry = step_summary(f_t, kappa, tau) if len(f_t) else {"steps": 0}
        entry["motions"] = len(sets[name])
        if name != "feasible" and len(f_t) and len(feasible):
            entry["auroc"] = auroc(feasible, f_t)
        figures[name] = entry
    infeasible = [f for n, f in scored.items() if n != "feasible" and len(f)]
    figures["auroc_all"] = auroc(feasible, np.concatenate(infeasible)) if infeasible else None
    return figures
