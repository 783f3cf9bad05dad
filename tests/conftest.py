"""Shared pytest set-up: headless rendering and the envs registered."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("HF_HUB_DISABLE_TELEMETRY", "1")

import fabco_envs  # noqa: E402,F401  (registers the env ids)
