"""The robot's inverse and forward dynamics models and the feasibility they give.

- IDM ``f_IDM(p_{t-k}, ..., p_t, p_{t+1}) -> a_t`` (paper Eq. IDM; the paper's experiments
  use k = 1, three poses). What the network sees (``idm_input``):

  - ``"paper"``: the three poses ``p_{t-1}, p_t, p_{t+1}`` as they are (normalised);
  - ``"delta"``: ``p_t`` and the two wrapped differences ``p_t - p_{t-1}``,
    ``p_{t+1} - p_t``: the same information, better conditioned;
  - ``"motion"``: the angles of ``p_t`` and the ``idm_past + 1`` wrapped differences
    ``p_{i+1} - p_i`` for ``i = t - idm_past .. t``, but not the position: the robot's
    response to a command does not depend on where it is (inside its reach), and an IDM
    that sees the position learns the robot data's accidental correlations between place
    and command, which bias its labels where the data are sparse (measured in
    ``docs/labels.md``). More past steps tell it the robot's velocity state under the
    command lag, which one difference only averages.

  What it predicts (``idm_target``): the ``"commanded"`` twist of the robot data (the
  paper's ``a_t``; saturated commands map many actions to one motion) or the
  ``"executed"`` twist, the command after the robot's rate limiter — the one action that
  reproduces the motion. The FDMs take the same kind of action.
- FDM: six independent models, one per pose component,
  ``f_FDM,d(p_t, a_t) -> p_{t+1,d}`` (paper Eq. FDM); each predicts the change
  ``p_{t+1,d} - p_{t,d}`` (wrapped for angles). By default (``fdm_velocity=True``) each also
  sees the previous step's change ``p_t - p_{t-1}``: the simulated robot has a command lag
  and acceleration limits, so its next pose depends on its current velocity, and without it
  the FDM's error on feasible motion is several times larger (which forces a larger sigma_f
  and blunts the estimator). ``fdm_velocity=False`` is the paper's FDM input exactly.
- Feasibility (paper Eqs. pose-level and overall):
  ``p~_{t+1} = f_FDM(p_t, f_IDM(p_{t-1}, p_t, p_{t+1}))``,
  ``f_{t,d} = exp(-|p~_{t+1,d} - p_{t+1,d}| / sigma_{f,d})``, ``f_t = agg_d f_{t,d}``.

Two estimator settings (``DynamicsModels.estimator``):

- ``"fabco"`` (default): what is known about the robot is added as structure
  (:mod:`fabco_feasibility.robot_prior`), because learned models extrapolate smoothly and call
  the impossible feasible:

      f_{t,d} = exp(-e_{t,d} / sigma_{f,d} - v_{t,d} / sigma_limit - r_{t,d} / sigma_reach)

  with ``e`` the models' error above, ``v`` by how much the demonstrated step exceeds the
  robot's speed and acceleration limits (its distance, per component, from the nearest step
  the robot could make), and ``r`` (positions only) how far the next pose lies past the
  volume the robot may move in: the task workspace (its sides and top,
  :func:`fabco_envs.workspace.workspace_excess`, no tolerance: the env ends a robot episode
  there) and the *operating box*, the positions the robot data covers (beyond a 2 mm
  tolerance), whichever it lies further past. sigma_f is calibrated per component on
  held-out robot data, for the pose noise of the poses scored (:meth:`DynamicsModels.
  at_pose_noise`); sigma_limit (2 mm, 10 mrad) and sigma_reach (2 mm) are design constants,
  independent of how noisy the networks are. ``f_t`` is the minimum over the components, so
  an infeasible motion along any single axis is caught;
- ``"kinematic"`` (default for the v1 arm envs, :attr:`fabco_envs.tasks.TaskSpec.estimator`):
  the ``"fabco"`` form with the operating box replaced by the arm's own model (the workspace
  term stays): the pose
  sequence is followed by warm-started IK and scored from the joint velocities and
  accelerations it needs, the twist the arm can reach at each configuration and the
  distance to the closest pose it reaches (:mod:`fabco_feasibility.arm_kinematics`);
- ``"paper"``: the paper's formula as written: no prior, ``f_t`` the mean over components.

Boundaries: the demonstrator is taken to be at rest before the first and after the last
pose (``p_{-1} = p_0`` and ``p_T = p_{T-1}``), so every one of the T steps gets an action and a
feasibility; the last step scores the stop.

All models are five-layer fully connected networks trained with L1 losses on normalised
quantities; the normalisation statistics are buffers saved with the weights. Everything is
saved through ``PyTorchModelHubMixin`` (``config.json`` + ``model.safetensors``).
"""

from __future__ import annotations

import copy
import json
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import nn

from fabco_dynamics.networks import IndependentMLPs, five_layer_mlp, numpy_forward, numpy_layers
from fabco_envs.pose_checks import pose_range_problems, pose_step_problem
from fabco_envs.robot import RobotLimits, robot_limits_from_file
from fabco_envs.robot_identity import robot_description, robot_mismatch
from fabco_envs.tasks import TaskSpec, current_task_id, task_spec
from fabco_envs.workspace import workspace_excess
from fabco_feasibility.arm_kinematics import DEFAULT_SIGMA_REACH_ARM, ArmKinematics
from fabco_feasibility.arm_scores import ARM_SLACK
from fabco_feasibility.robot_prior import DEFAULT_SLACK, project_onto_limits, reach_excess
from fabco_feasibility.scores import (
    check_finite_poses,
    overall_feasibility,
    pose_difference,
)
from fabco_hub.checkpoint import (
    MAX_STEPS,
    MAX_WIDTH,
    SafetensorsModelMixin,
    check_size,
    check_task_rate,
)

ESTIMATORS = ("fabco", "kinematic", "paper")
IDM_INPUTS = ("paper", "delta", "motion")
IDM_TARGETS = ("commanded", "executed")
DEFAULT_SIGMA_LIMIT = (0.002, 0.01)
"""Scales (m, rad per step) on which a demonstrated step's excess over the robot's speed and
acceleration limits lowers f_{t,d}: 2.4 mm (12 mrad) over them alone makes the handle
vibrate; at 20 Hz and 0.25 m/s, 1.2x the speed limit already costs the step its weight."""
TORCH_BATCH = 256
"""From this many transitions on, inference runs in torch (multi-threaded matmuls); below
it, in a numpy snapshot of the weights (a fraction of torch's per-call cost)."""
INFERENCE_CHUNK = 2048
"""Transitions per torch forward pass when labelling many: the activations of a chunk stay
in the CPU's caches, which one pass over every transition would not
(``benchmarks/feasibility_latency.py`` measures the throughput)."""
_ALL = slice(None)
"""Every column of a normalised input (see :meth:`DynamicsModels._inputs`)."""
DEFAULT_SIGMA_REACH = 0.002
"""Scale (m) on which the distance past the operating box lowers f_{t,d}: 2.4 mm past it
alone makes the handle vibrate (f < 0.3)."""


@dataclass(frozen=True)
class Feasibility:
    """Feasibility of a pose sequence of T steps.

    Attributes:
        f_t: overall feasibility per step (T,), in [0, 1].
        f_td: pose-level feasibility per step and component (T, 6), in [0, 1].
        actions: IDM action estimates (T, 6), m/s and rad/s.
        predicted: the predicted next poses p~_{t+1} (T, 6), m and rad.
    """

    f_t: np.ndarray
    f_td: np.ndarray
    actions: np.ndarray
    predicted: np.ndarray


def _stat_buffer(module: nn.Module, name: str, size: int, fill: float) -> None:
    module.register_buffer(name, torch.full((size,), fill))


OPERATING_BOX_TOLERANCE = 0.005
"""How far (m) the robot data may lie past the reachable box (soft joint limits, contacts)."""


def _finite_number(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and np.isfinite(value)


def _checked_noise_table(table: Any) -> dict[str, list] | None:
    """``sigma_f_by_noise`` as plain lists, or a ``ValueError`` naming what is wrong."""
    if table is None:
        return None
    try:
        levels = np.asarray(table["pose_noise"], dtype=float)
        sigmas = np.asarray(table["sigma_f"], dtype=float)
    except (TypeError, KeyError, ValueError):
        levels = sigmas = np.empty(0)
    if (
        levels.ndim != 1
        or len(levels) < 1
        or sigmas.shape != (len(levels), 6)
        or levels[0] != 0
        or np.any(np.diff(levels) <= 0)
        or not np.all(np.isfinite(sigmas))
        or np.any(sigmas <= 0)
    ):
        raise ValueError(
            "sigma_f_by_noise must be {'pose_noise': [0, increasing levels (m)], 'sigma_f': "
            f"[[6 values > 0] per level]}}, got {table!r}"
        )
    return {"pose_noise": levels.tolist(), "sigma_f": sigmas.tolist()}


class DynamicsModels(
    nn.Module,
    SafetensorsModelMixin,
    library_name="fabco",
    tags=["fabco", "robotics", "dynamics-model", "feasibility"],
):
    """IDM + per-component FDM of one robot in one task, and the feasibility estimator.

    Args:
        task: the task the robot data came from: its spec, env id or short name (kept as
            ``task``, the Gymnasium env id, and as ``spec``).
        fps: rate of the pose sequences (Hz).
        robot_limits: :meth:`fabco_envs.RobotLimits.to_dict` of the robot.
        sigma_f: per-component scale of the pose-level feasibility (6,), m and rad (or one
            value for all); set by calibration after training.
        estimator: ``"fabco"``, ``"kinematic"`` (v1 arm tasks only) or ``"paper"`` (see the
            module docstring).
        idm_hidden, fdm_hidden: hidden widths of the IDM and of each FDM network.
        slack: relative margin on the limits in the ``"fabco"`` estimator.
        sigma_reach: scale (m) of the operating-box penalty in the ``"fabco"`` estimator.
        sigma_limit: scales (m, rad) of the speed/acceleration-limit penalty (linear, angular).
        operating_box: ``[[xmin, ymin, zmin], [xmax, ymax, zmax]]`` (m), the positions the
            robot data covers (set by training); None: the robot's reachable box in the task.
        fdm_velocity: whether the FDM also sees ``p_t - p_{t-1}`` (module docstring).
        idm_input: ``"paper"``, ``"delta"`` or ``"motion"`` (module docstring).
        idm_past: past pose differences the ``"motion"`` IDM sees (>= 1; 1 otherwise).
        idm_target: ``"commanded"`` or ``"executed"``: what the IDM predicts and the FDM
            takes (module docstring; provenance, set by training).
        sigma_f_by_noise: sigma_f calibrated for poses with position noise (set by
            calibration): ``{"pose_noise": [n_0 = 0, n_1, ...] (m, increasing), "sigma_f":
            [[6 values] per level]}``; :meth:`at_pose_noise` interpolates it. None: only
            ``sigma_f`` is known (models calibrated on exact poses only).
        pose_noise: std (m) of the white position noise of the poses these models score
            (the pose source's, recorded in a dataset's sidecar); ``sigma_f`` belongs to it.
        robot: :func:`fabco_feasibility.arm_kinematics.robot_description` of the robot
            the data came from (MJCF, its hash, the arm's limits); None: this installation's
            robot for ``task``. A description of another robot (another MJCF, tool
            attachment, limits or env) is refused with a ``ValueError``.
    """

    def __init__(
        self,
        task: TaskSpec | str,
        fps: float = 20.0,
        robot_limits: dict[str, Any] | None = None,
        sigma_f: list[float] | float = 0.01,
        estimator: str = "fabco",
        idm_hidden: int = 128,
        fdm_hidden: int = 64,
        slack: float = DEFAULT_SLACK,
        sigma_reach: float = DEFAULT_SIGMA_REACH,
        sigma_limit: tuple[float, float] | list[float] = DEFAULT_SIGMA_LIMIT,
        fdm_velocity: bool = True,
        operating_box: list[list[float]] | None = None,
        idm_input: str = "delta",
        idm_past: int = 1,
        idm_target: str = "commanded",
        sigma_f_by_noise: dict[str, list] | None = None,
        pose_noise: float = 0.0,
        robot: dict[str, Any] | None = None,
    ) -> None:
        super().__init__()
        task = current_task_id(task, stacklevel=3)
        spec = task_spec(task)
        self.spec = spec
        if estimator not in ESTIMATORS:
            raise ValueError(f"estimator must be one of {ESTIMATORS}, got {estimator!r}")
        if idm_input not in IDM_INPUTS:
            raise ValueError(f"idm_input must be one of {IDM_INPUTS}, got {idm_input!r}")
        if idm_target not in IDM_TARGETS:
            raise ValueError(f"idm_target must be one of {IDM_TARGETS}, got {idm_target!r}")
        check_size("idm_past", idm_past, MAX_STEPS)
        if idm_past > 1 and idm_input != "motion":
            raise ValueError(f"idm_past must be 1 unless idm_input='motion', got {idm_past!r}")
        self.idm_input, self.idm_past, self.idm_target = idm_input, int(idm_past), idm_target
        self.task = spec.env_id
        installed = robot_description(spec)
        if robot is not None and not isinstance(robot, dict):
            raise ValueError(f"robot must be a robot description (an object), got {robot!r}")
        if robot is not None and (mismatch := robot_mismatch(robot, installed)):
            raise ValueError(f"these dynamics models were trained for another robot: {mismatch}")
        self.robot = installed if robot is None else robot
        self.fps = check_task_rate(spec, fps)
        self.robot_limits = robot_limits_from_file(robot_limits)
        self.estimator = estimator
        self._kinematics: ArmKinematics | None = None
        if estimator == "kinematic":
            self._kinematics = ArmKinematics(spec)
        if not _finite_number(slack) or not 0 <= slack <= 1:
            raise ValueError(f"slack must be a relative margin in [0, 1], got {slack!r}")
        self.slack = float(slack)
        for name, size in (("idm_hidden", idm_hidden), ("fdm_hidden", fdm_hidden)):
            check_size(name, size, MAX_WIDTH)
        if not isinstance(fdm_velocity, bool):
            raise ValueError(f"fdm_velocity must be true or false, got {fdm_velocity!r}")
        if not _finite_number(sigma_reach) or not sigma_reach > 0:
            raise ValueError(f"sigma_reach must be > 0, got {sigma_reach!r}")
        self.sigma_reach = float(sigma_reach)
        if (
            not isinstance(sigma_limit, list | tuple)
            or len(sigma_limit) != 2
            or not all(_finite_number(s) and s > 0 for s in sigma_limit)
        ):
            raise ValueError(f"sigma_limit must be two values > 0 (m, rad), got {sigma_limit!r}")
        self.sigma_limit = (float(sigma_limit[0]), float(sigma_limit[1]))
        self._sigma_limit = np.repeat(self.sigma_limit, 3)
        self.idm_hidden, self.fdm_hidden = idm_hidden, fdm_hidden
        self.fdm_velocity = bool(fdm_velocity)
        self.sigma_f = sigma_f  # validated by the setter
        self.sigma_f_by_noise = _checked_noise_table(sigma_f_by_noise)
        if not _finite_number(pose_noise) or pose_noise < 0:
            raise ValueError(f"pose_noise must be a std >= 0 (m), got {pose_noise!r}")
        self.pose_noise = float(pose_noise)
        reach = spec.robot_volume(self.robot_limits)
        if operating_box is None:
            box = reach
        else:
            try:
                box = np.asarray(operating_box, dtype=float)
            except (TypeError, ValueError):
                box = np.empty(0)
            if box.shape != (2, 3) or not np.all(np.isfinite(box)) or not np.all(box[0] <= box[1]):
                raise ValueError(
                    f"operating_box must be [[min x, y, z], [max x, y, z]], got {operating_box!r}"
                )
            past = np.maximum(reach[0] - box[0], box[1] - reach[1])
            if np.any(past > OPERATING_BOX_TOLERANCE):
                axis = "xyz"[int(np.argmax(past))]
                raise ValueError(
                    f"operating_box reaches {past.max() * 1000:.0f} mm past {self.task}'s "
                    f"reachable box along {axis}: these models' robot data come from another "
                    "task or robot"
                )
        self.operating_box = box
        self.workspace = spec.workspace

        self._inference: _NumpyNetworks | None = None
        idm_in = 3 + 6 * (self.idm_past + 1) if idm_input == "motion" else 18
        self.idm = five_layer_mlp(idm_in, 6, idm_hidden)
        self.fdm = IndependentMLPs(6, 18 if self.fdm_velocity else 12, fdm_hidden)
        for name in ("pose", "delta", "action"):
            _stat_buffer(self, f"{name}_mean", 6, 0.0)
            _stat_buffer(self, f"{name}_std", 6, 1.0)

    # ------------------------------------------------------------------ config
    @classmethod
    def check_saved_config(cls, config: dict[str, Any], source: str) -> None:
        """Refuse (one-line ``ValueError``) a saved ``config.json`` whose robot is not this
        installation's robot for its task (another MJCF, tool attachment, arm limits or env);
        :func:`fabco_hub.models.load_model` calls it before fetching any weights."""
        robot, task = config.get("robot"), config.get("task")
        if robot is None or not isinstance(task, str):
            return
        task = current_task_id(task, warn=False)  # the constructor warns about an old id
        if not isinstance(robot, dict):
            raise ValueError(f"{source}: 'robot' in config.json must be an object, got {robot!r}")
        if mismatch := robot_mismatch(robot, robot_description(task_spec(task))):
            raise ValueError(
                f"{source}: these dynamics models were trained for another robot: {mismatch}"
            )

    @property
    def sigma_f(self) -> np.ndarray:
        """Per-component sigma_f (6,), m for x, y, z and rad for the angles."""
        return self._sigma_f.copy()

    @sigma_f.setter
    def sigma_f(self, value: list[float] | float | np.ndarray) -> None:
        sigma = np.broadcast_to(np.asarray(value, dtype=float), (6,)).copy()
        if not np.all(np.isfinite(sigma)) or np.any(sigma <= 0):
            raise ValueError(f"sigma_f must be > 0 (scalar or 6 values), got {value!r}")
        self._sigma_f = sigma

    @property
    def dt(self) -> float:
        """Step period (s)."""
        return 1.0 / self.fps

    @property
    def aggregation(self) -> str:
        """How f_t aggregates the components: ``"min"`` (fabco, kinematic) or ``"mean"``
        (paper)."""
        return "mean" if self.estimator == "paper" else "min"

    @property
    def kinematics(self) -> ArmKinematics | None:
        """The arm's kinematic model (``estimator="kinematic"``), else None."""
        return self._kinematics

    def arm_penalty(self, sequences: Sequence[np.ndarray]) -> np.ndarray:
        """The arm's terms of ``-ln f_{t,d}`` for the steps of pose sequences (T_i, 6), all
        followed by the IK at once, end to end (sum T_i, 6)
        (:meth:`fabco_feasibility.arm_kinematics.ArmKinematics.penalty_many`)."""
        if self._kinematics is None:
            raise ValueError(f"estimator {self.estimator!r} has no arm model")
        k = self._kinematics
        return k.penalty_many(
            sequences, k.follow_many(sequences), self.dt, self.sigma_limit, DEFAULT_SIGMA_REACH_ARM
        )

    def _save_pretrained(self, save_directory: Any) -> None:
        # sigma_f is calibrated after construction: config.json is written from ``config``
        # (the current attributes), not from the constructor's arguments.
        super()._save_pretrained(save_directory)
        (save_directory / "config.json").write_text(json.dumps(self.config, indent=2))

    def with_estimator(self, estimator: str, sigma_f: np.ndarray | float) -> DynamicsModels:
        """A copy sharing these networks with another estimator setting and sigma_f (the
        noise calibration carries over, but to the paper's single sigma_f)."""
        table = None if estimator == "paper" else self.sigma_f_by_noise
        other = DynamicsModels(
            **{
                **self.config,
                "task": self.spec,
                "estimator": estimator,
                "sigma_f": sigma_f,
                "sigma_f_by_noise": table,
            }
        )
        other.load_state_dict(self.state_dict())
        return other.eval()

    def at_pose_noise(self, pose_noise: float) -> DynamicsModels:
        """A copy sharing these networks that scores poses with white position noise of std
        ``pose_noise`` (m): sigma_f interpolated linearly between the calibrated levels of
        :attr:`sigma_f_by_noise`.

        Raises ``ValueError`` for a negative value or one past the largest calibrated level;
        models without the table (calibrated on exact poses only) keep their sigma_f, with a
        ``UserWarning`` when ``pose_noise`` > 0."""
        if not _finite_number(pose_noise) or pose_noise < 0:
            raise ValueError(f"pose_noise must be a std >= 0 (m), got {pose_noise!r}")
        table = self.sigma_f_by_noise
        if table is None:
            if pose_noise > 0:
                warnings.warn(
                    f"these dynamics models of {self.task} were calibrated on exact poses only "
                    f"(no sigma_f_by_noise): poses with {pose_noise * 1000:g} mm of noise are "
                    "scored with that sigma_f; retrain them (train.py dynamics) to calibrate "
                    "for noise",
                    UserWarning,
                    stacklevel=2,
                )
            sigma = self.sigma_f
        else:
            levels, sigmas = np.asarray(table["pose_noise"]), np.asarray(table["sigma_f"])
            if pose_noise > levels[-1] + 1e-12:
                raise ValueError(
                    f"pose_noise {pose_noise * 1000:g} mm is past the {levels[-1] * 1000:g} mm "
                    f"these models were calibrated for"
                )
            sigma = np.array([np.interp(pose_noise, levels, sigmas[:, d]) for d in range(6)])
        # A shallow copy shares the networks and the arm's model (nothing to rebuild).
        other = copy.copy(self)
        other.sigma_f = sigma
        other.pose_noise = float(pose_noise)
        return other

    def check_compatible(
        self, task: str, fps: float, robot_limits: RobotLimits | dict | None = None
    ) -> None:
        """Raise ``ValueError`` unless these models fit data of ``task`` at ``fps`` recorded
        with ``robot_limits``."""
        problems = []
        if task != self.task:
            problems.append(f"task {task!r} (models: {self.task!r})")
        if abs(float(fps) - self.fps) > 1e-9:
            problems.append(f"fps {fps} (models: {self.fps})")
        if robot_limits is not None:
            limits = (
                robot_limits
                if isinstance(robot_limits, RobotLimits)
                else RobotLimits.from_dict(robot_limits)
            )
            if limits != self.robot_limits:
                problems.append(f"robot limits {limits} (models: {self.robot_limits})")
        if problems:
            raise ValueError("these dynamics models do not fit the data: " + "; ".join(problems))

    # ------------------------------------------------------------------ normalisation
    def train(self, mode: bool = True) -> DynamicsModels:
        """As ``nn.Module.train``; also drops the inference snapshot of the weights."""
        self._inference = None
        return super().train(mode)

    def load_state_dict(self, *args: Any, **kwargs: Any) -> Any:
        """As ``nn.Module.load_state_dict``; also drops the inference snapshot."""
        self._inference = None
        return super().load_state_dict(*args, **kwargs)

    def set_normalization(self, stats: dict[str, tuple[np.ndarray, np.ndarray]]) -> None:
        """Set mean/std (6,) of ``pose``, ``delta`` (per-step pose change) and ``action``."""
        self._inference = None
        for name, (mean, std) in stats.items():
            getattr(self, f"{name}_mean").copy_(torch.as_tensor(mean, dtype=torch.float32))
            getattr(self, f"{name}_std").copy_(
                torch.as_tensor(np.maximum(std, 1e-6), dtype=torch.float32)
            )

    def _norm(self, name: str, x: torch.Tensor) -> torch.Tensor:
        return (x - getattr(self, f"{name}_mean")) / getattr(self, f"{name}_std")

    # ------------------------------------------------------------------ networks
    def _inputs(self, network: str, *inputs: Any) -> list[tuple[str, Any, slice]]:
        """The inputs of ``network``, in order, each as (the name of its normalisation, the
        physical input, the columns kept after normalising); numpy arrays or torch tensors.

        ``"idm"``: one pose window (N, idm_past + 2, 6), ``p_{t-idm_past} .. p_t, p_{t+1}``
        oldest first (see :attr:`idm_input`); ``"fdm"``: ``p_t``, ``p_t - p_{t-1}``, ``a_t``.
        """
        if network == "idm":
            (window,) = inputs
            if self.idm_input == "paper":
                return [("pose", window[:, i], _ALL) for i in range(3)]
            steps = window[:, 1:] - window[:, :-1]
            wrapped = (steps[..., 3:] + np.pi) % (2 * np.pi) - np.pi
            steps = (torch.cat if isinstance(steps, torch.Tensor) else np.concatenate)(
                [steps[..., :3], wrapped], -1
            )
            head = ("pose", window[:, -2], _ALL if self.idm_input == "delta" else slice(3, None))
            return [head, *[("delta", steps[:, i], _ALL) for i in range(steps.shape[1])]]
        pose, delta_prev, action = inputs
        if self.fdm_velocity:
            return [("pose", pose, _ALL), ("delta", delta_prev, _ALL), ("action", action, _ALL)]
        return [("pose", pose, _ALL), ("action", action, _ALL)]

    def idm_normalized(self, window: torch.Tensor) -> torch.Tensor:
        """Normalised IDM output (N, 6) for pose windows (N, idm_past + 2, 6)."""
        parts = self._inputs("idm", window)
        return self.idm(torch.cat([self._norm(n, x)[:, c] for n, x, c in parts], dim=-1))

    def fdm_normalized(
        self, pose: torch.Tensor, delta_prev: torch.Tensor, action: torch.Tensor
    ) -> torch.Tensor:
        """Normalised FDM output (N, 6) (pose change) for physical inputs (N, 6) each."""
        parts = self._inputs("fdm", pose, delta_prev, action)
        return self.fdm(torch.cat([self._norm(n, x)[:, c] for n, x, c in parts], -1))

    @property
    def _networks(self) -> _NumpyNetworks:
        if self._inference is None:
            self._inference = _NumpyNetworks(self)
        return self._inference

    def _run(self, network: str, inputs: tuple[np.ndarray, ...]) -> np.ndarray:
        """Physical output (N, 6) of ``network`` for physical inputs (N, 6) each: in numpy
        below ``TORCH_BATCH`` transitions, else in torch (``INFERENCE_CHUNK`` at a time)."""
        target = "action" if network == "idm" else "delta"
        if len(inputs[0]) < TORCH_BATCH:
            return self._networks.run(network, inputs)
        run = self.idm_normalized if network == "idm" else self.fdm_normalized
        with torch.inference_mode():
            tensors = [torch.as_tensor(x, dtype=torch.float32) for x in inputs]
            out = torch.cat(
                [
                    run(*(t[i : i + INFERENCE_CHUNK] for t in tensors))
                    for i in range(0, len(tensors[0]), INFERENCE_CHUNK)
                ]
            )
            std, mean = getattr(self, f"{target}_std"), getattr(self, f"{target}_mean")
            return (out * std + mean).double().numpy()

    def inverse(
        self,
        poses_prev: np.ndarray,
        poses: np.ndarray,
        poses_next: np.ndarray,
        history: np.ndarray | None = None,
    ) -> np.ndarray:
        """IDM actions (N, 6) in m/s, rad/s from p_{t-1}, p_t, p_{t+1} (N, 6 each).

        ``history`` (N, idm_past - 1, 6), oldest first, holds the poses before ``p_{t-1}``
        that a ``"motion"`` IDM with ``idm_past > 1`` sees; None: at rest before ``p_{t-1}``.
        """
        return self.inverse_window(self.window(poses_prev, poses, poses_next, history))

    def window(
        self,
        poses_prev: np.ndarray,
        poses: np.ndarray,
        poses_next: np.ndarray,
        history: np.ndarray | None = None,
    ) -> np.ndarray:
        """The IDM's pose windows (N, idm_past + 2, 6) (see :meth:`inverse`)."""
        older = self.idm_past - 1
        if history is None:
            history = np.repeat(np.asarray(poses_prev, dtype=float)[:, None], older, axis=1)
        history = np.asarray(history, dtype=float).reshape(len(poses), older, 6)
        return np.concatenate([history, np.stack([poses_prev, poses, poses_next], axis=1)], axis=1)

    def inverse_window(self, window: np.ndarray) -> np.ndarray:
        """IDM actions (N, 6) in m/s, rad/s for pose windows (N, idm_past + 2, 6)."""
        return self._run("idm", (window,))

    def forward_delta(
        self, poses_prev: np.ndarray, poses: np.ndarray, actions: np.ndarray
    ) -> np.ndarray:
        """FDM's predicted pose change p~_{t+1} - p_t (N, 6) for p_{t-1}, p_t, a_t (N, 6 each)
        (``p_{t-1}`` is used only with ``fdm_velocity``)."""
        return self._run("fdm", (poses, pose_difference(poses, poses_prev), actions))

    # ------------------------------------------------------------------ feasibility
    def transition_feasibility(
        self,
        poses_prev: np.ndarray,
        poses: np.ndarray,
        poses_next: np.ndarray,
        history: np.ndarray | None = None,
        arm_penalty: np.ndarray | None = None,
    ) -> Feasibility:
        """Feasibility of the N transitions ``p_t -> p_{t+1}`` given ``p_{t-1}`` (N, 6 each)
        and, for an IDM with ``idm_past > 1``, the ``history`` before it (see :meth:`inverse`).

        ``arm_penalty`` (N, 6): the kinematic estimator's arm terms of these transitions
        (from a sequence followed by the IK, :meth:`arm_penalty`); None: each transition is
        followed on its own from the arm's home posture (slower, no warm start)."""
        actions = self.inverse(poses_prev, poses, poses_next, history)
        delta_prev = pose_difference(poses, poses_prev)
        delta = self._run("fdm", (poses, delta_prev, actions))  # forward_delta, sharing delta_prev
        demonstrated = pose_difference(poses_next, poses)
        scaled = np.abs(pose_difference(demonstrated, delta)) / self._sigma_f
        if self.estimator in ("fabco", "kinematic"):
            allowed = project_onto_limits(
                poses,
                delta_prev,
                demonstrated,
                self.robot_limits,
                self.dt,
                self.slack if self.estimator == "fabco" else ARM_SLACK,
            )
            scaled += np.abs(demonstrated - allowed) / self._sigma_limit
        if self.estimator in ("fabco", "kinematic"):
            excess = workspace_excess(poses_next[:, :3], *self.workspace)
            if self.estimator == "fabco":
                excess = np.maximum(excess, reach_excess(poses_next[:, :3], self.operating_box))
            scaled[:, :3] += excess / self.sigma_reach
        if self.estimator == "kinematic":
            if arm_penalty is None:
                lone = list(np.stack([poses_prev, poses, poses_next], axis=1))
                arm_penalty = self.arm_penalty(lone)[1::3]
            scaled += arm_penalty
        f_td = np.exp(-scaled)
        predicted = poses + delta
        return Feasibility(overall_feasibility(f_td, self.aggregation), f_td, actions, predicted)

    def feasibility(self, poses: np.ndarray) -> Feasibility:
        """Actions and feasibility of every step of a pose sequence (T, 6) at ``fps``.

        The demonstrator is at rest before the first and after the last pose (see the module
        docstring). Raises ``ValueError`` naming frames that hold NaN or inf, and positions or
        angles no pose in m and rad can have (mm? degrees?, :mod:`fabco_envs.pose_checks`);
        warns (``UserWarning``) when steps are faster than any person or robot moves — they
        are scored (as infeasible), but the warning names the likely unit mistake.
        """
        return self.feasibility_many([poses])[0]

    def feasibility_many(self, sequences: Sequence[np.ndarray]) -> list[Feasibility]:
        """:meth:`feasibility` of each pose sequence (T_i, 6), all labelled together: the
        kinematic estimator's IK follows every sequence at once
        (:meth:`fabco_feasibility.arm_kinematics.ArmKinematics.follow_many`) and the
        networks see all transitions in one batch. Each result is that sequence's own (the
        networks' float32 arithmetic may differ by ~1e-7 between batch sizes)."""
        checked = [self._checked_poses(p) for p in sequences]
        full = [p for p in checked if len(p)]
        penalties = None
        if self._kinematics is not None and full:
            for poses in full:
                self._kinematics.check_reach(poses)
            penalties = self.arm_penalty(full)
        results: list[Feasibility] = []
        if full:
            parts = [self._sequence_transitions(p) for p in full]
            columns = [
                None if parts[0][i] is None else np.concatenate([part[i] for part in parts])
                for i in range(4)
            ]
            joined = self.transition_feasibility(*columns, penalties)
            ends = np.cumsum([len(p) for p in full])[:-1]
            fields = ("f_t", "f_td", "actions", "predicted")
            split = [np.split(getattr(joined, name), ends) for name in fields]
            results = [Feasibility(*values) for values in zip(*split, strict=True)]
        empty = np.zeros((0, 6))
        found = iter(results)
        return [
            next(found) if len(p) else Feasibility(np.zeros(0), empty, empty, empty)
            for p in checked
        ]

    def _checked_poses(self, poses: np.ndarray) -> np.ndarray:
        """``poses`` as a float (T, 6) array, or the input errors and warnings of
        :meth:`feasibility`."""
        poses = check_finite_poses(poses)
        if poses.ndim != 2 or poses.shape[-1] != 6:
            raise ValueError(f"poses must have shape (T, 6), got {poses.shape}")
        if problems := pose_range_problems(poses):
            raise ValueError("poses: " + "; ".join(problems))
        if step := pose_step_problem(poses, self.fps):
            warnings.warn(f"poses: {step}", UserWarning, stacklevel=4)
        return poses

    def _sequence_transitions(self, poses: np.ndarray) -> tuple[Any, ...]:
        """``p_{t-1}``, ``p_t``, ``p_{t+1}`` (T, 6 each) and the IDM's older ``history`` of the
        T steps of ``poses`` (T >= 1), at rest before the first and after the last pose."""
        k = self.idm_past
        padded = np.vstack([np.repeat(poses[:1], k, axis=0), poses, poses[-1:]])
        history = (
            np.stack([padded[i : i + len(poses)] for i in range(k - 1)], axis=1) if k > 1 else None
        )
        return padded[k - 1 : -2], padded[k:-1], padded[k + 1 :], history

    def replay(self, poses: np.ndarray) -> np.ndarray:
        """The FDM's replayed next poses p~_{t+1} (T, 6) of the steps of a pose sequence
        (T, 6), the learned models alone (no prior, whatever the estimator)."""
        poses = check_finite_poses(poses)
        prev, cur, nxt, history = self._sequence_transitions(poses)
        return cur + self.forward_delta(prev, cur, self.inverse(prev, cur, nxt, history))

    def errors(self, poses: np.ndarray) -> np.ndarray:
        """Per-step, per-component |p~_{t+1} - p_{t+1}| (T, 6) of a pose sequence (m, rad):
        the learned models' error alone, whatever the estimator."""
        poses = check_finite_poses(poses)
        nxt = np.vstack([poses[1:], poses[-1:]])
        return np.abs(pose_difference(self.replay(poses), nxt))


class _NumpyNetworks:
    """A float32 numpy snapshot of the trained networks and their normalisation, for small
    batches: the layers of :func:`fabco_dynamics.networks.numpy_layers`, the inputs of
    :meth:`DynamicsModels._inputs`. numpy's per-call cost is a fraction of torch's, which
    matters when the online estimator scores one pose per call (a test checks both agree).
    """

    def __init__(self, models: DynamicsModels) -> None:
        self.models = models
        self.layers = {"idm": numpy_layers(models.idm), "fdm": numpy_layers(models.fdm)}
        self.stats = {
            name: tuple(
                getattr(models, f"{name}_{part}").detach().cpu().numpy().astype(np.float32)
                for part in ("mean", "std")
            )
            for name in ("pose", "delta", "action")
        }
        self._input_stats: dict[str, tuple[np.ndarray, np.ndarray]] = {}

    def run(self, network: str, inputs: tuple[np.ndarray, ...]) -> np.ndarray:
        """As :meth:`DynamicsModels._run`, in numpy."""
        parts = self.models._inputs(network, *inputs)
        if network not in self._input_stats:
            # The inputs' layout is fixed by the models' config: one mean and std for the
            # whole input row, so it is normalised in one pass (the same float32 numbers).
            self._input_stats[network] = tuple(
                np.concatenate([self.stats[n][i][c] for n, _, c in parts]) for i in (0, 1)
            )
        mean, std = self._input_stats[network]
        raw = np.concatenate([x[:, c] for _, x, c in parts], axis=1)
        h = numpy_forward(self.layers[network], (raw.astype(np.float32) - mean) / std)
        mean, std = self.stats["action" if network == "idm" else "delta"]
        return (h * std + mean).astype(np.float64)
