"""The visual feedback figure: a real PNG with the path views and the six f_{t,d} panels."""

from __future__ import annotations

from pathlib import Path

import matplotlib.image
import numpy as np
import pytest

from fabco_datasets.feedback_figure import feedback_figure, plot_feedback


def demonstration(length: int = 60) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A half circle of poses (m, rad) whose feasibility drops in the middle."""
    t = np.linspace(0.0, np.pi, length)
    poses = np.zeros((length, 6))
    poses[:, 0], poses[:, 1], poses[:, 2] = 0.1 * np.cos(t), 0.1 * np.sin(t), 0.05 + 0.02 * t
    poses[:, 5] = t
    f_td = np.ones((length, 6))
    f_td[length // 3 : length // 2, 0] = 0.2
    f_td[:, 5] = np.linspace(1.0, 0.5, length)
    return poses, f_td.min(axis=1), f_td


def test_png_is_written(tmp_path: Path) -> None:
    poses, f_t, f_td = demonstration()
    workspace = (np.array([-0.125, -0.125, 0.0]), np.array([0.125, 0.125, 0.25]))
    path = plot_feedback(
        poses, f_t, f_td, tmp_path / "fb" / "demo-0.png", workspace=workspace, title="demo 0"
    )
    assert path == tmp_path / "fb" / "demo-0.png"
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert path.stat().st_size > 30_000
    image = matplotlib.image.imread(path)
    assert image.shape[:2] == (800, 1200)
    assert image[..., :3].std() > 0.05  # not a blank canvas


def test_figure_has_the_path_views_colour_bar_and_six_component_panels() -> None:
    poses, f_t, f_td = demonstration()
    figure = feedback_figure(poses, f_t, f_td, title="demo 0", kappa=0.6)
    axes = figure.axes
    assert len(axes) == 2 + 1 + 6
    assert [(a.get_xlabel(), a.get_ylabel()) for a in axes[:2]] == [
        ("x (m)", "z (m)"),
        ("x (m)", "y (m)"),
    ]
    assert axes[2].get_ylabel() == "feasibility $f_t$"
    titles = [a.get_title() for a in axes[3:]]
    assert titles == [f"$f_{{t,{n}}}$" for n in ("x", "y", "z", "roll", "pitch", "yaw")]
    for d, ax in enumerate(axes[3:]):
        curve, threshold = ax.get_lines()
        np.testing.assert_array_equal(curve.get_ydata(), f_td[:, d])
        np.testing.assert_allclose(curve.get_xdata()[-1], (len(poses) - 1) / 20)
        assert list(threshold.get_ydata()) == [0.6, 0.6]
    colours = axes[0].collections[0].get_array()
    np.testing.assert_allclose(colours, (f_t[:-1] + f_t[1:]) / 2)
    assert figure.get_suptitle() == "demo 0"


def test_a_single_frame_and_bad_shapes(tmp_path: Path) -> None:
    poses, f_t, f_td = demonstration(1)
    assert plot_feedback(poses, f_t, f_td, tmp_path / "one.png").is_file()
    with pytest.raises(ValueError, match=r"expected poses \(T, 6\)"):
        feedback_figure(poses, f_t, f_td[:, :3])
