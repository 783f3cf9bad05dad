"""The robot's inverse and forward dynamics models and the feasibility they give.

- IDM ``f_IDM(p_{t-1}, p_t, p_{t+1}) -> a_t`` (paper Eq. IDM, with the three poses of the
  paper's experiments). The network sees ``p_t`` and the two wrapped differences
  ``p_t - p_{t-1}``, ``p_{t+1} - p_t``: the same information, better conditioned.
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
  (:mod:`fabco_policies.robot_prior`), because learned models extrapolate smoothly and call
  the impossible feasible:

      f_{t,d} = exp(-e_{t,d} / sigma_{f,d} - v_{t,d} / sigma_limit - r_{t,d} / sigma_reach)

  with ``e`` the models' error above, ``v`` by how much the demonstrated step exceeds the
  robot's speed and acceleration limits (its distance, per component, from the nearest step
  the robot could make), and ``r`` (positions only) how far the next pose lies outside the
  *operating box* — the positions the robot data covers, i.e. where the robot has been seen
  to operate (the task workspace, for data recorded there as in the paper), beyond a 2 mm
  tolerance. sigma_f is calibrated per component on held-out robot data; sigma_limit
  (2 mm, 10 mrad) and sigma_reach (2 mm) are design constants, independent of how noisy
  the networks are. ``f_t`` is the minimum over the components, so an infeasible motion
  along any single axis is caught;
- ``"paper"``: the paper's formula as written: no prior, ``f_t`` the mean over components.

Boundaries: the demonstrator is taken to be at rest before the first and after the last
pose (``p_{-1} = p_0`` and ``p_T = p_{T-1}``), so every one of the T steps gets an action and a
feasibility; the last step scores the stop.

All models are five-layer fully connected networks trained with L1 losses on normalised
quantities; the normalisation statistics are buffers saved with the weights. Everything is
saved through ``PyTorchModelHubMixin`` (``config.json`` + ``model.safetensors``).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import nn

from fabco_envs.robot import RobotLimits
from fabco_envs.tasks import task_spec
from fabco_policies.checkpoint import SafetensorsModelMixin
from fabco_policies.feasibility import (
    check_finite_poses,
    overall_feasibility,
    pose_difference,
)
from fabco_policies.networks import IndependentMLPs, five_layer_mlp
from fabco_policies.robot_prior import DEFAULT_SLACK, project_onto_limits, reach_excess

ESTIMATORS = ("fabco", "paper")
DEFAULT_SIGMA_LIMIT = (0.002, 0.01)
"""Scales (m, rad per step) on which a demonstrated step's excess over the robot's speed and
acceleration limits lowers f_{t,d}: 2.4 mm (12 mrad) over them alone makes the handle
vibrate; at 20 Hz and 0.25 m/s, 1.2x the speed limit already costs the step its weight."""
TORCH_BATCH = 256
"""From this many transitions on, inference runs in torch (multi-threaded matmuls); below
it, in a numpy snapshot of the weights (a fraction of torch's per-call cost)."""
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


class DynamicsModels(
    nn.Module,
    SafetensorsModelMixin,
    library_name="fabco",
    tags=["fabco", "robotics", "dynamics-model", "feasibility"],
):
    """IDM + per-component FDM of one robot in one task, and the feasibility estimator.

    Args:
        task: Gymnasium env id the robot data came from.
        fps: rate of the pose sequences (Hz).
        robot_limits: :meth:`fabco_envs.RobotLimits.to_dict` of the robot.
        sigma_f: per-component scale of the pose-level feasibility (6,), m and rad (or one
            value for all); set by calibration after training.
        estimator: ``"fabco"`` or ``"paper"`` (see the module docstring).
        idm_hidden, fdm_hidden: hidden widths of the IDM and of each FDM network.
        slack: relative margin on the limits in the ``"fabco"`` estimator.
        sigma_reach: scale (m) of the operating-box penalty in the ``"fabco"`` estimator.
        sigma_limit: scales (m, rad) of the speed/acceleration-limit penalty (linear, angular).
        operating_box: ``[[xmin, ymin, zmin], [xmax, ymax, zmax]]`` (m), the positions the
            robot data covers (set by training); None: the robot's reachable box in the task.
        fdm_velocity: whether the FDM also sees ``p_t - p_{t-1}`` (module docstring).
    """

    def __init__(
        self,
        task: str,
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
    ) -> None:
        super().__init__()
        workspace = task_spec(task).workspace
        if estimator not in ESTIMATORS:
            raise ValueError(f"estimator must be one of {ESTIMATORS}, got {estimator!r}")
        if not fps > 0:
            raise ValueError(f"fps must be > 0, got {fps!r}")
        self.task = task
        self.fps = float(fps)
        self.robot_limits = RobotLimits.from_dict(robot_limits or {})
        self.estimator = estimator
        self.slack = float(slack)
        if not sigma_reach > 0:
            raise ValueError(f"sigma_reach must be > 0, got {sigma_reach!r}")
        self.sigma_reach = float(sigma_reach)
        if len(sigma_limit) != 2 or not all(s > 0 for s in sigma_limit):
            raise ValueError(f"sigma_limit must be two values > 0 (m, rad), got {sigma_limit!r}")
        self.sigma_limit = (float(sigma_limit[0]), float(sigma_limit[1]))
        self._sigma_limit = np.repeat(self.sigma_limit, 3)
        self.idm_hidden, self.fdm_hidden = idm_hidden, fdm_hidden
        self.fdm_velocity = bool(fdm_velocity)
        self.sigma_f = sigma_f  # validated by the setter
        if operating_box is None:
            box = self.robot_limits.reach(*workspace)
        else:
            box = np.asarray(operating_box, dtype=float)
            if box.shape != (2, 3) or not np.all(box[0] <= box[1]):
                raise ValueError(
                    f"operating_box must be [[min x, y, z], [max x, y, z]], got {operating_box!r}"
                )
        self.operating_box = box

        self._inference: _NumpyNetworks | None = None
        self.idm = five_layer_mlp(18, 6, idm_hidden)
        self.fdm = IndependentMLPs(6, 18 if self.fdm_velocity else 12, fdm_hidden)
        for name in ("pose", "delta", "action"):
            _stat_buffer(self, f"{name}_mean", 6, 0.0)
            _stat_buffer(self, f"{name}_std", 6, 1.0)

    # ------------------------------------------------------------------ config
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
        """How f_t aggregates the components: ``"min"`` (fabco) or ``"mean"`` (paper)."""
        return "min" if self.estimator == "fabco" else "mean"

    @property
    def config(self) -> dict[str, Any]:
        """The constructor arguments (what ``config.json`` holds)."""
        return {
            "task": self.task,
            "fps": self.fps,
            "robot_limits": self.robot_limits.to_dict(),
            "sigma_f": self._sigma_f.tolist(),
            "estimator": self.estimator,
            "idm_hidden": self.idm_hidden,
            "fdm_hidden": self.fdm_hidden,
            "slack": self.slack,
            "sigma_reach": self.sigma_reach,
            "sigma_limit": list(self.sigma_limit),
            "operating_box": self.operating_box.tolist(),
            "fdm_velocity": self.fdm_velocity,
        }

    def _save_pretrained(self, save_directory: Any) -> None:
        # sigma_f is calibrated after construction: keep config.json in step with it.
        super()._save_pretrained(save_directory)
        (save_directory / "config.json").write_text(json.dumps(self.config, indent=2))

    def with_estimator(self, estimator: str, sigma_f: np.ndarray | float) -> DynamicsModels:
        """A copy sharing these networks with another estimator setting and sigma_f."""
        other = DynamicsModels(**{**self.config, "estimator": estimator, "sigma_f": sigma_f})
        other.load_state_dict(self.state_dict())
        return other.eval()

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
    def idm_normalized(
        self, pose: torch.Tensor, delta_prev: torch.Tensor, delta_next: torch.Tensor
    ) -> torch.Tensor:
        """Normalised IDM output (N, 6) for physical inputs (N, 6) each."""
        features = torch.cat(
            [
                self._norm("pose", pose),
                self._norm("delta", delta_prev),
                self._norm("delta", delta_next),
            ],
            dim=-1,
        )
        return self.idm(features)

    def fdm_normalized(
        self, pose: torch.Tensor, delta_prev: torch.Tensor, action: torch.Tensor
    ) -> torch.Tensor:
        """Normalised FDM output (N, 6) (pose change) for physical inputs (N, 6) each."""
        parts = [self._norm("pose", pose), self._norm("action", action)]
        if self.fdm_velocity:
            parts.insert(1, self._norm("delta", delta_prev))
        return self.fdm(torch.cat(parts, -1))

    @property
    def _networks(self) -> _NumpyNetworks:
        if self._inference is None:
            self._inference = _NumpyNetworks(self)
        return self._inference

    def inverse(
        self, poses_prev: np.ndarray, poses: np.ndarray, poses_next: np.ndarray
    ) -> np.ndarray:
        """IDM actions (N, 6) in m/s, rad/s from p_{t-1}, p_t, p_{t+1} (N, 6 each)."""
        inputs = (poses, pose_difference(poses, poses_prev), pose_difference(poses_next, poses))
        if len(poses) < TORCH_BATCH:
            return self._networks.inverse(*inputs)
        with torch.inference_mode():
            out = self.idm_normalized(*(torch.as_tensor(x, dtype=torch.float32) for x in inputs))
            return (out * self.action_std + self.action_mean).double().numpy()

    def forward_delta(
        self, poses_prev: np.ndarray, poses: np.ndarray, actions: np.ndarray
    ) -> np.ndarray:
        """FDM's predicted pose change p~_{t+1} - p_t (N, 6) for p_{t-1}, p_t, a_t (N, 6 each)
        (``p_{t-1}`` is used only with ``fdm_velocity``)."""
        inputs = (poses, pose_difference(poses, poses_prev), actions)
        if len(poses) < TORCH_BATCH:
            return self._networks.forward_delta(*inputs)
        with torch.inference_mode():
            out = self.fdm_normalized(*(torch.as_tensor(x, dtype=torch.float32) for x in inputs))
            return (out * self.delta_std + self.delta_mean).double().numpy()

    # ------------------------------------------------------------------ feasibility
    def transition_feasibility(
        self, poses_prev: np.ndarray, poses: np.ndarray, poses_next: np.ndarray
    ) -> Feasibility:
        """Feasibility of the N transitions ``p_t -> p_{t+1}`` given ``p_{t-1}`` (N, 6 each)."""
        actions = self.inverse(poses_prev, poses, poses_next)
        delta = self.forward_delta(poses_prev, poses, actions)
        demonstrated = pose_difference(poses_next, poses)
        scaled = np.abs(pose_difference(demonstrated, delta)) / self._sigma_f
        if self.estimator == "fabco":
            allowed = project_onto_limits(
                poses,
                pose_difference(poses, poses_prev),
                demonstrated,
                self.robot_limits,
                self.dt,
                self.slack,
            )
            scaled += np.abs(demonstrated - allowed) / self._sigma_limit
            excess = reach_excess(poses_next[:, :3], self.operating_box)
            scaled[:, :3] += excess / self.sigma_reach
        f_td = np.exp(-scaled)
        predicted = poses + delta
        return Feasibility(overall_feasibility(f_td, self.aggregation), f_td, actions, predicted)

    def feasibility(self, poses: np.ndarray) -> Feasibility:
        """Actions and feasibility of every step of a pose sequence (T, 6) at ``fps``.

        The demonstrator is at rest before the first and after the last pose (see the module
        docstring). Raises ``ValueError`` naming frames that hold NaN or inf.
        """
        poses = check_finite_poses(poses)
        if poses.ndim != 2:
            raise ValueError(f"poses must have shape (T, 6), got {poses.shape}")
        if len(poses) == 0:
            empty = np.zeros((0, 6))
            return Feasibility(np.zeros(0), empty, empty, empty)
        padded = np.vstack([poses[:1], poses, poses[-1:]])
        return self.transition_feasibility(padded[:-2], padded[1:-1], padded[2:])

    def errors(self, poses: np.ndarray) -> np.ndarray:
        """Per-step, per-component |p~_{t+1} - p_{t+1}| (T, 6) of a pose sequence (m, rad)."""
        result = self.feasibility(poses)
        padded_next = np.vstack([poses[1:], poses[-1:]])
        return np.abs(pose_difference(result.predicted, padded_next))


class _NumpyNetworks:
    """A float32 numpy snapshot of the trained networks, for small batches.

    Same maths as :meth:`DynamicsModels.idm_normalized` / :meth:`fdm_normalized` (a test
    checks it); numpy's per-call cost is a fraction of torch's, which matters when the
    online estimator scores one pose per call.
    """

    def __init__(self, models: DynamicsModels) -> None:
        def array(t: torch.Tensor) -> np.ndarray:
            return t.detach().cpu().numpy().astype(np.float32, copy=True)

        linears = [m for m in models.idm if isinstance(m, nn.Linear)]
        self.idm = [(array(m.weight).T.copy(), array(m.bias)) for m in linears]
        self.fdm = [
            (array(w), array(b)) for w, b in zip(models.fdm.weights, models.fdm.biases, strict=True)
        ]
        self.stats = {
            name: (array(getattr(models, f"{name}_mean")), array(getattr(models, f"{name}_std")))
            for name in ("pose", "delta", "action")
        }
        self.fdm_velocity = models.fdm_velocity

    def _norm(self, name: str, x: np.ndarray) -> np.ndarray:
        mean, std = self.stats[name]
        return (x.astype(np.float32) - mean) / std

    def _denorm(self, name: str, x: np.ndarray) -> np.ndarray:
        mean, std = self.stats[name]
        return (x * std + mean).astype(np.float64)

    def inverse(
        self, pose: np.ndarray, delta_prev: np.ndarray, delta_next: np.ndarray
    ) -> np.ndarray:
        h = np.concatenate(
            [
                self._norm("pose", pose),
                self._norm("delta", delta_prev),
                self._norm("delta", delta_next),
            ],
            axis=1,
        )
        for i, (weight, bias) in enumerate(self.idm):
            h = h @ weight + bias
            if i < len(self.idm) - 1:
                np.maximum(h, 0.0, out=h)
        return self._denorm("action", h)

    def forward_delta(
        self, pose: np.ndarray, delta_prev: np.ndarray, action: np.ndarray
    ) -> np.ndarray:
        parts = [self._norm("pose", pose), self._norm("action", action)]
        if self.fdm_velocity:
            parts.insert(1, self._norm("delta", delta_prev))
        h = np.concatenate(parts, axis=1)[None]
        for i, (weight, bias) in enumerate(self.fdm):
            h = np.matmul(h, weight) + bias
            if i < len(self.fdm) - 1:
                np.maximum(h, 0.0, out=h)
        return self._denorm("delta", h[..., 0].T)
