"""Simulated demonstrators in the real demonstration-mode envs.

The feasibility feedback here comes from :func:`standin_feasibility`, a TEST STAND-IN built
from the known robot limits, not from the FABCO estimator (IDM + FDM), which lives in
``fabco_policies``. It lets these tests check the demonstrators' response to feedback on
their own.
"""

from __future__ import annotations

import functools
import math
from dataclasses import fields, replace

import gymnasium as gym
import numpy as np
import pytest

from fabco_demonstrators.simulated import CORRECTIONS, SimulatedDemonstrator
from fabco_demonstrators.subjects import SUBJECT_PRIORS, SubjectParams
from fabco_envs.peg_insertion import LEFT_VIAL
from fabco_envs.robot import RobotLimits
from fabco_envs.tasks import task_spec

TASKS = ("peg", "circle")
ENV_IDS = {"peg": "fabco/PegInsertion-v0", "circle": "fabco/CircleTracing-v0"}
FEEDBACK = {"none": (False, False), "visual": (False, True), "haptic": (True, False)}
FEEDBACK["visuo-haptic"] = (True, True)
SUBJECTS = tuple(range(6))
DEMOS = 8
FPS = 20.0
LIMITS = RobotLimits()
STANDIN_POSITION_SCALE = 0.005
"""Stand-in: metres beyond the reachable box that lower f by a factor e."""
STANDIN_SPEED_SCALE = 0.025
"""Stand-in: m/s above the speed limit that lower f by a factor e."""
TAU = 0.7
ON_TABLE = 0.005
"""Circle: steps with the tip this low (m) count as tracing."""


def standin_feasibility(poses: np.ndarray, reach: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """TEST STAND-IN for the feasibility estimator, from the robot's known limits.

    A step is infeasible when its pose lies beyond the reachable box ``reach`` ((2, 3): low,
    high; the workspace grown by 20 mm) or its speed over the last step exceeds the robot's
    linear speed limit. ``f_t = exp(-(beyond / 5 mm + over_speed / 0.025 m/s))`` with
    ``beyond`` summed over the axes; ``f_td`` applies each position axis's own excess and its
    share of the velocity; angles score 1. The first step has no speed (no previous pose).

    Returns:
        f_t (T,) and f_td (T, 6).
    """
    poses = np.asarray(poses, dtype=float)
    velocity = np.zeros((len(poses), 3))
    velocity[1:] = np.diff(poses[:, :3], axis=0) * FPS
    speed = np.linalg.norm(velocity, axis=1)
    beyond = np.maximum(np.maximum(reach[0] - poses[:, :3], poses[:, :3] - reach[1]), 0.0)
    over = np.maximum(speed - LIMITS.max_linear_speed, 0.0)
    share = np.divide(
        np.abs(velocity), speed[:, None], out=np.zeros_like(velocity), where=speed[:, None] > 0
    )
    f_td = np.ones((len(poses), 6))
    f_td[:, :3] = np.exp(
        -(beyond / STANDIN_POSITION_SCALE + share * over[:, None] / STANDIN_SPEED_SCALE)
    )
    f_t = np.exp(-(beyond.sum(axis=1) / STANDIN_POSITION_SCALE + over / STANDIN_SPEED_SCALE))
    return f_t, f_td


def haptic_pwm(f_t: float) -> float:
    """The paper's haptic signal: ``1 - f_t`` when it reaches tau = 0.7, else 0."""
    return 1.0 - f_t if 1.0 - f_t >= TAU else 0.0


def demonstrate(
    env: gym.Env,
    demonstrator: SimulatedDemonstrator,
    index: int,
    haptic: bool,
    visual: bool,
    pwm_schedule: dict[int, float] | None = None,
) -> tuple[np.ndarray, np.ndarray, dict, bool, bool]:
    """One demonstration as a session runner would do it.

    Haptic: the stand-in scores each new step online and the PWM goes to ``next_pose``
    (or ``pwm_schedule[call]`` for the calls it names, call 1 being the first
    ``next_pose``). Visual: the stand-in's ``f_t``/``f_td`` go to ``review``. Stops when the
    demonstrator finishes or the env terminates / truncates.

    Returns:
        poses (T, 6), f_t (T,), the last info, terminated, truncated.
    """
    pose = demonstrator.begin(index)
    _, info = env.reset(options={"initial_pose": pose})
    reach = env.unwrapped.reach
    poses, pwm, call = [pose], 0.0, 1
    terminated = truncated = False
    while True:
        if pwm_schedule is not None:
            pwm = pwm_schedule.get(call, 0.0)
        pose = demonstrator.next_pose(pwm)
        if pose is None:
            break
        _, _, terminated, truncated, info = env.step(pose)
        poses.append(pose)
        call += 1
        if haptic:
            pwm = haptic_pwm(float(standin_feasibility(np.array(poses[-2:]), reach)[0][-1]))
        if terminated or truncated:
            break
    poses = np.array(poses)
    f_t, f_td = standin_feasibility(poses, reach)
    if visual:
        demonstrator.review(poses, f_t, f_td)
    return poses, f_t, info, terminated, truncated


def tracing_speed(poses: np.ndarray) -> float:
    """Mean tip speed (m/s) over the steps that end on the table (circle)."""
    speed = np.linalg.norm(np.diff(poses[:, :3], axis=0), axis=1) * FPS
    return float(speed[poses[1:, 2] <= ON_TABLE].mean())


@functools.cache
def session(
    task: str, feedback: str, seed: int = 0, model: str = "feedback"
) -> dict[str, np.ndarray]:
    """SUBJECTS x DEMOS demonstrations under one feedback condition by the subject ``model``:
    per-demo arrays (subjects, demos) of mean stand-in f, workspace violation and mean
    speed."""
    haptic, visual = FEEDBACK[feedback]
    env = gym.make(ENV_IDS[task], mode="demonstration")
    out = {key: np.zeros((len(SUBJECTS), DEMOS)) for key in ("f", "violation", "speed", "ended")}
    for i, subject in enumerate(SUBJECTS):
        demonstrator = SimulatedDemonstrator(task, subject, seed=seed, model=model)
        for k in range(DEMOS):
            poses, f_t, info, _, truncated = demonstrate(env, demonstrator, k, haptic, visual)
            out["f"][i, k] = f_t.mean()
            out["violation"][i, k] = info["workspace_violation"]
            out["ended"][i, k] = not truncated  # the subject finished within the time limit
            out["speed"][i, k] = tracing_speed(poses) if task == "circle" else np.nan
    env.close()
    return out


# ---------------------------------------------------------------------- parameters
def test_params_are_seeded_documented_and_in_range() -> None:
    names = {f.name for f in fields(SubjectParams)}
    for task in TASKS:
        priors = SUBJECT_PRIORS[task]
        assert set(priors) == names
        assert all(prior.models and prior.low <= prior.high for prior in priors.values())
        draws = [SubjectParams.draw(task, s) for s in range(40)]
        for subject, params in enumerate(draws):
            rng = np.random.default_rng(
                np.random.SeedSequence([subject, task_spec(task).seed_code])
            )
            assert params == SubjectParams(**{n: priors[n].draw(rng) for n in priors})
            assert params == SubjectParams.draw(ENV_IDS[task], subject)
            for name in names:
                assert priors[name].low <= getattr(params, name) <= priors[name].high, name
            assert params.direction in (-1.0, 1.0)
        assert len(set(draws)) == len(draws)
        speeds = np.array([p.speed for p in draws])
        assert np.mean(speeds > LIMITS.max_linear_speed) > (0.9 if task == "circle" else 0.5)
    peg = [SubjectParams.draw("peg", s) for s in range(40)]
    assert np.mean([p.clearance > 0.23 for p in peg]) > 0.6  # the workspace top
    assert SubjectParams.draw("peg", 3) != SubjectParams.draw("circle", 3)


def test_bad_arguments_are_refused() -> None:
    with pytest.raises(ValueError, match="unknown task"):
        SimulatedDemonstrator("juggling", 0)
    with pytest.raises(ValueError, match="subject"):
        SubjectParams.draw("peg", -1)
    demonstrator = SimulatedDemonstrator("fabco/PegInsertion-v0", 0)
    assert demonstrator.task == "peg"
    with pytest.raises(RuntimeError, match="begin"):
        demonstrator.next_pose(0.0)
    demonstrator.begin(0)
    with pytest.raises(ValueError, match="PWM"):
        demonstrator.next_pose(1.5)
    with pytest.raises(ValueError, match="same T"):
        demonstrator.review(np.zeros((5, 6)), np.ones(4), np.ones((5, 6)))


# ---------------------------------------------------------------------- motion
@pytest.mark.parametrize("task", TASKS)
def test_a_demonstration_completes_the_task(task: str) -> None:
    env = gym.make(ENV_IDS[task], mode="demonstration")
    for subject in range(3):
        demonstrator = SimulatedDemonstrator(task, subject)
        poses, _, info, terminated, truncated = demonstrate(env, demonstrator, 0, False, False)
        # The subject ends the demonstration by itself; completing the task does not end it.
        assert not terminated and not truncated and demonstrator.next_pose(0.0) is None
        if task == "peg":
            assert info["inserted"] and not info["obstacle_contact"]
            assert np.all(np.abs(poses[-1, :2] - LEFT_VIAL) <= 0.002)  # accurate insertion
        else:
            assert info["laps"] >= 5 and info["hausdorff"] <= 0.03
            # After the touch-down, up to the lift-off that follows the fifth lap.
            tracing = poses[30 : np.flatnonzero(poses[:, 2] <= 0.002)[-1] + 1]
            assert len(tracing) > len(poses) // 2 and poses[-1, 2] > 0.02  # lifted at the end
            assert np.all(tracing[:, 2] >= 0.0) and np.all(tracing[:, 2] <= 0.002)
            radius = np.linalg.norm(tracing[:, :2], axis=1)
            assert abs(np.mean(radius) - 0.08) < 0.004
    env.close()


def test_same_seed_same_poses() -> None:
    env = gym.make(ENV_IDS["circle"], mode="demonstration")

    def run(seed: int) -> list[np.ndarray]:
        demonstrator = SimulatedDemonstrator("circle", 2, seed=seed)
        return [demonstrate(env, demonstrator, k, True, True)[0] for k in range(3)]

    first, again, other = run(5), run(5), run(6)
    assert all(np.array_equal(a, b) for a, b in zip(first, again, strict=True))
    assert not np.array_equal(first[0][: len(other[0])], other[0][: len(first[0])])
    env.close()


# ---------------------------------------------------------------------- feedback
def test_without_feedback_demonstrations_are_mostly_infeasible() -> None:
    peg, circle = session("peg", "none"), session("circle", "none")
    assert peg["ended"].all() and circle["ended"].all()
    assert peg["violation"].mean() > 0.5  # peg: leaving the workspace
    assert np.mean(circle["speed"] > LIMITS.max_linear_speed) > 0.8  # circle: too fast
    for result in (peg, circle):  # no systematic move toward feasibility
        assert result["f"][:, -3:].mean() <= result["f"][:, :2].mean() + 0.03


@pytest.mark.parametrize("feedback", ["visual", "haptic", "visuo-haptic"])
@pytest.mark.parametrize("task", TASKS)
def test_feedback_raises_feasibility_over_demonstrations(task: str, feedback: str) -> None:
    result, control = session(task, feedback), session(task, "none")
    assert result["ended"].all()
    early, late = result["f"][:, :2].mean(), result["f"][:, -3:].mean()
    assert late > early + 0.02
    assert late > control["f"][:, -3:].mean() + 0.1


@pytest.mark.parametrize("task", TASKS)
def test_the_oracle_model_slows_and_corrects_at_once_after_the_reaction_delay(task: str) -> None:
    env = gym.make(ENV_IDS[task], mode="demonstration")
    subject = 0
    demonstrator = SimulatedDemonstrator(task, subject, model="oracle")
    params = demonstrator.params
    free = demonstrate(env, demonstrator, 0, False, False)[0]
    # Vibration from the rise over the wall (peg) or from steady tracing (circle) onward.
    onset = int(np.argmax(free[:, 2] > 0.12)) if task == "peg" else 60
    schedule = {call: 0.8 for call in range(onset, 10 * len(free))}
    demonstrator = SimulatedDemonstrator(task, subject, model="oracle")
    buzzed = demonstrate(env, demonstrator, 0, False, False, schedule)[0]
    delay = round(params.reaction_delay * FPS)
    react = onset + delay  # the first pose that can differ
    assert np.array_equal(buzzed[:react], free[:react])
    assert not np.array_equal(buzzed[react], free[react])
    speed_free = np.linalg.norm(np.diff(free[:, :3], axis=0), axis=1) * FPS
    speed_buzzed = np.linalg.norm(np.diff(buzzed[:, :3], axis=0), axis=1) * FPS
    window = slice(react + 4, react + 14)
    assert speed_buzzed[window].mean() < 0.8 * speed_free[window].mean()
    if task == "peg":
        assert params.clearance > params.safe_clearance
        assert buzzed[:, 2].max() < free[:, 2].max() - 0.005  # lowers toward the workspace
    env.close()


@pytest.mark.parametrize("model", ["feedback", "oracle"])
def test_circle_tracing_speed_falls_under_feedback(model: str) -> None:
    # The oracle aims under the robot's limit; the feedback model knows no limit and slows
    # until the figure stops showing red: the stand-in's f_t = 0.7 speed.
    limit = LIMITS.max_linear_speed
    if model == "feedback":
        limit += STANDIN_SPEED_SCALE * np.log(1.0 / 0.7)
    control = session("circle", "none", model=model)["speed"].mean(axis=0)  # per demo
    assert control[-3:].mean() >= control[0] - 0.01  # no slowing without feedback
    natural = control[0]  # the feedback sessions' first plans are the same
    for feedback in ("visual", "haptic", "visuo-haptic"):
        speed = session("circle", feedback, model=model)["speed"].mean(axis=0)
        assert speed[-3:].mean() < min(natural - 0.05, limit), feedback
        assert speed[-3:].mean() < control[-3:].mean() - 0.05, feedback
        if feedback == "visual":  # between demonstrations only
            assert speed[0] == natural and speed[-3:].mean() < speed[0] - 0.05
        else:  # online slowing already in the first demonstration
            assert speed[0] < natural - 0.05, feedback


def test_each_population_is_another_draw_of_people_and_population_0_is_unchanged():
    spec = task_spec("peg")
    rng = np.random.default_rng(np.random.SeedSequence([3, spec.seed_code]))
    priors = SUBJECT_PRIORS["peg"]
    legacy = SubjectParams(**{n: priors[n].draw(rng) for n in priors})
    assert SubjectParams.draw("peg", 3) == legacy == SubjectParams.draw("peg", 3, population=0)
    others = {SubjectParams.draw("peg", 3, population=p).speed for p in range(1, 6)}
    assert len(others) == 5 and legacy.speed not in others
    assert SubjectParams.draw("peg", 3, 2) == SubjectParams.draw("fabco/PegInsertion-v0", 3, 2)
    with pytest.raises(ValueError, match="population"):
        SubjectParams.draw("peg", 3, population=-1)


def test_the_arm_tasks_are_demonstrated_by_the_same_people():
    for v0, v1 in (("peg", "fabco/PegInsertionArm-v0"), ("circle", "fabco/CircleTracingArm-v0")):
        assert SubjectParams.draw(v1, 4) == SubjectParams.draw(v0, 4)
        arm = SimulatedDemonstrator(v1, 4, seed=2)
        floating = SimulatedDemonstrator(v0, 4, seed=2)
        np.testing.assert_array_equal(arm.begin(0), floating.begin(0))
        np.testing.assert_array_equal(arm.next_pose(0.0), floating.next_pose(0.0))


# ---------------------------------------------------------------------- the feedback model
def closed_loop(
    task: str,
    model: str,
    demos: int,
    replay: list[tuple[list[float], np.ndarray, np.ndarray]] | None = None,
) -> tuple[list[np.ndarray], list[tuple[list[float], np.ndarray, np.ndarray]]]:
    """Visuo-haptic demonstrations by subject 1: the stand-in's online PWM and its review
    feedback, or (``replay``) exactly the feedback of an earlier run, per demonstration
    (the PWM of every ``next_pose`` call, f_t, f_td). Returns the poses and the feedback."""
    env = gym.make(ENV_IDS[task], mode="demonstration")
    reach = env.unwrapped.reach
    demonstrator = SimulatedDemonstrator(task, 1, seed=3, model=model)
    all_poses, feedback = [], []
    for k in range(demos):
        poses, pwms = [demonstrator.begin(k)], []
        pwm = 0.0
        while True:
            if replay is not None:
                calls = replay[k][0]
                pwm = calls[len(pwms)] if len(pwms) < len(calls) else 0.0
            pwms.append(pwm)
            pose = demonstrator.next_pose(pwm)
            if pose is None:
                break
            poses.append(pose)
            pwm = haptic_pwm(float(standin_feasibility(np.array(poses[-2:]), reach)[0][-1]))
        poses = np.array(poses)
        f_t, f_td = standin_feasibility(poses, reach) if replay is None else replay[k][1:]
        all_poses.append(poses)
        if len(f_t) != len(poses):  # behaviour already differs from the replayed run
            break
        demonstrator.review(poses, f_t, f_td)
        feedback.append((pwms, f_t, f_td))
    env.close()
    return all_poses, feedback


@pytest.mark.parametrize("task", TASKS)
def test_the_feedback_model_never_reads_the_robots_limit_or_workspace(
    task: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    from fabco_demonstrators import simulated

    reference, feedback = {}, {}
    for model in ("feedback", "oracle"):
        reference[model], feedback[model] = closed_loop(task, model, 4)
    env_class = task_spec(task).env_class
    monkeypatch.setattr(simulated, "SPEED_LIMIT", 0.5)
    monkeypatch.setattr(env_class, "workspace_low", env_class.workspace_low - 0.1)
    monkeypatch.setattr(env_class, "workspace_high", env_class.workspace_high + 0.1)
    for model in ("feedback", "oracle"):
        again, _ = closed_loop(task, model, 4, replay=feedback[model])
        same = len(again) == len(reference[model]) and all(
            np.array_equal(a, b) for a, b in zip(again, reference[model], strict=True)
        )
        # The same feedback gives the same behaviour; the oracle, which reads the limit and
        # the workspace, shows that the changed robot is noticed where it is read.
        assert same == (model == "feedback"), model


def vibrate(task: str, pwm_of_call: dict[int, float], subject: int = 0) -> SimulatedDemonstrator:
    """One demonstration by the feedback model with the PWM ``pwm_of_call[call]`` (0 for
    calls it does not name, call 1 being the first ``next_pose``)."""
    demonstrator = SimulatedDemonstrator(task, subject)
    demonstrator.begin(0)
    call = 1
    while demonstrator.next_pose(pwm_of_call.get(call, 0.0)) is not None:
        call += 1
    return demonstrator


@pytest.mark.parametrize("task", TASKS)
def test_vibration_search_keeps_a_correction_only_if_the_vibration_drops(task: str) -> None:
    params = SubjectParams.draw(task, 0)
    probe = math.ceil(params.probe_time * FPS)
    onset = 20
    first = SimulatedDemonstrator(task, 0).search_order[0]
    # Vibration that never weakens: every correction tried is undone, none is kept.
    steady = vibrate(task, {c: 0.9 for c in range(onset, 100_000)})
    assert len(steady.trials) >= 3 and not any(kept for _, kept in steady.trials)
    order = SimulatedDemonstrator(task, 0).search_order
    assert sorted(order) == sorted(CORRECTIONS[task])
    assert [c for c, _ in steady.trials[: len(order)]] == order  # each in turn
    # Weakening by less than the subject notices: not kept either.
    faint = {c: 0.9 for c in range(onset, onset + probe // 2)}
    faint |= {c: 0.8 for c in range(onset + probe // 2, onset + 3 * probe)}
    assert vibrate(task, faint).trials[0] == (first, False)
    # Vibration that stops while the first correction is tried: it is kept and tried first
    # next time.
    stops = vibrate(task, {c: 0.9 for c in range(onset, onset + probe // 2)})
    assert stops.trials == [(first, True)] and stops.search_order[0] == first


def test_vibration_search_finds_what_stops_the_vibration() -> None:
    # Vibration whenever the tip is above 0.2 m: only lowering the arc stops it.
    demonstrator = SimulatedDemonstrator("peg", 4)
    assert demonstrator.params.clearance > 0.21
    heights = []
    for k in range(8):
        pose, top = demonstrator.begin(k), 0.0
        while pose is not None:
            top = max(top, pose[2])
            pose = demonstrator.next_pose(0.9 if pose[2] > 0.2 else 0.0)
        heights.append(top)
    assert demonstrator.search_order[0] == "lower"
    assert np.mean(heights[-3:]) < heights[0] - 0.01


def test_the_review_reads_where_the_figure_is_red_and_is_sometimes_wrong() -> None:
    choices = {"lower": 0, "slow": 0}
    for subject in range(40):
        demonstrator = SimulatedDemonstrator("peg", subject)
        pose, poses = demonstrator.begin(0), []
        while pose is not None:
            poses.append(pose)
            pose = demonstrator.next_pose(0.0)
        poses = np.array(poses)
        top = poses[:, 2] > poses[:, 2].max() - 0.01
        for weak, reading in ((2, "lower"), (0, "slow")):
            f_td = np.ones((len(poses), 6))
            f_td[top, weak] = 0.3
            demonstrator.review(poses, np.where(top, 0.5, 1.0), f_td)
            choices[reading] += demonstrator.choices[-1] == reading
    # Red at the top of the arc with a weak z reads "too high", a weak x "too fast"; a
    # subject misreads with probability 0.1-0.3.
    assert 0.6 * 40 < choices["lower"] < 40 and 0.6 * 40 < choices["slow"] < 40


def test_speed_varies_within_a_demonstration_and_motor_noise_grows_with_speed() -> None:
    base = replace(SubjectParams.draw("circle", 2), tremor_amplitude=0.0, drift_std=1e-9)

    def tracing(model: str, speed: float) -> tuple[float, float]:
        """(cv of the tip speed, sd of the radius) over the tracing of one demo."""
        demonstrator = SimulatedDemonstrator("circle", 2, replace(base, speed=speed), model=model)
        pose, poses = demonstrator.begin(0), []
        while pose is not None:
            poses.append(pose)
            pose = demonstrator.next_pose(0.0)
        poses = np.array(poses)[40:-40]
        step = np.linalg.norm(np.diff(poses[:, :2], axis=0), axis=1)
        return float(step.std() / step.mean()), float(np.linalg.norm(poses[:, :2], axis=1).std())

    (cv_slow, sd_slow), (_, sd_fast) = tracing("feedback", 0.2), tracing("feedback", 0.4)
    (cv_oracle, sd_oracle_slow), (_, sd_oracle_fast) = (
        tracing("oracle", 0.2),
        tracing("oracle", 0.4),
    )
    assert cv_slow > 2 * cv_oracle and cv_slow > 0.02
    assert sd_fast > 1.3 * sd_slow
    assert sd_oracle_fast == pytest.approx(sd_oracle_slow, rel=0.1)
