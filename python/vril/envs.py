"""The Gymnasium environment of a vril task.

What the policy gets is what vril's own policy gets, nothing more: the head camera's
RGB (uint8, 120x160x3) and metric depth (float32, 120x160, 0 where the sensor has no
return), the gripper-point history ``p_{t-4:t}`` (float32, 5x9: five ticks, newest
first, of the three gripper points x, y, z in the robot's base frame) and whether the
gripper is closed. An action is the paper's control ``u_t``: angular velocity (rad/s)
and linear velocity (m/s) of the gripper target in the base frame, then the gripper
(closed at >= 0.5); one step is one 100 ms tick through the same safety governor every
other driver of vril goes through.

The episode runs to the task's time limit, as in ``vril eval``; then the task's own
judge runs once (it acts on the world, as the paper's people did: it lifts what should
be held, it pulls what should be seated). Success ends the episode as ``terminated``
with reward 1; failure ends it as ``truncated`` (the time ran out) with reward 0. Every
other step gives reward 0. ``info`` holds the tick, the governor's interventions so far
and, at the end, the verdict and the failure modes by the task's own names.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from vril import _native

FRAME_SHAPE = (120, 160)
HISTORY_SHAPE = (5, 9)
# The governor passes at most 0.1 m and 0.3 rad a tick: faster controls are limited.
MAX_SPEED_M_S = 1.0
MAX_TURN_RAD_S = 3.0


def _camel(task: str) -> str:
    return "".join(part.capitalize() for part in task.replace("x2", "X2").split("-"))


def env_id(task: str) -> str:
    """The Gymnasium id of a task: ``grasp-and-place`` -> ``vril/GraspAndPlace-v0``."""
    return f"vril/{_camel(task)}-v0"


ENV_IDS = [env_id(t) for t in _native.tasks()]


def register_envs() -> None:
    """Registers every task's id (idempotent)."""
    for task in _native.tasks():
        if env_id(task) not in gym.registry:
            gym.register(
                id=env_id(task),
                entry_point="vril.envs:VrilEnv",
                kwargs={"task": task},
            )


class VrilEnv(gym.Env):
    """One vril task as a Gymnasium environment (see the module's text)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, task: str, render_mode: str | None = None, noise: bool = True):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode {render_mode!r} is not supported (one of: rgb_array, or None)"
            )
        self._env = _native.Env(task, noise)
        self.task = task
        self.render_mode = render_mode
        self.time_limit_ticks = self._env.time_limit_ticks
        h, w = FRAME_SHAPE
        self.observation_space = spaces.Dict(
            {
                "rgb": spaces.Box(0, 255, (h, w, 3), np.uint8),
                "depth": spaces.Box(0.0, self._env.max_depth_m, (h, w), np.float32),
                # Base-frame positions: the arm reaches about a metre.
                "gripper_history": spaces.Box(-3.0, 3.0, HISTORY_SHAPE, np.float32),
                "gripper_closed": spaces.Discrete(2),
            }
        )
        turn, speed = MAX_TURN_RAD_S, MAX_SPEED_M_S
        self.action_space = spaces.Box(
            low=np.array([-turn] * 3 + [-speed] * 3 + [0.0], np.float32),
            high=np.array([turn] * 3 + [speed] * 3 + [1.0], np.float32),
            dtype=np.float32,
        )
        self._split = "train"
        self._last_obs: dict[str, Any] | None = None

    @staticmethod
    def _observation(raw: dict[str, Any]) -> dict[str, Any]:
        h, w = FRAME_SHAPE
        return {
            "rgb": np.frombuffer(raw["rgb"], np.uint8).reshape(h, w, 3).copy(),
            "depth": np.frombuffer(raw["depth"], "<f4").reshape(h, w).astype(np.float32),
            "gripper_history": np.asarray(raw["gripper_history"], np.float32).reshape(
                HISTORY_SHAPE
            ),
            "gripper_closed": int(raw["gripper_closed"]),
        }

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Initial state ``seed`` of ``options["split"]`` (``"train"``, the default, or
        ``"test"``): the state ``vril eval --split SPLIT --seed SEED`` starts from. Without
        a seed, the next one from the environment's own generator."""
        super().reset(seed=seed)
        options = options or {}
        split = options.get("split", "train")
        if split not in ("train", "test"):
            raise ValueError(f"options['split'] is {split!r} (one of: 'train', 'test')")
        if seed is None:
            seed = int(self.np_random.integers(0, 2**31 - 1))
        if seed < 0:
            raise ValueError(f"seed is {seed} (initial states are numbered from 0)")
        self._split = split
        raw, info = self._env.reset(seed, split)
        info["split"] = split
        info["seed"] = seed
        self._last_obs = self._observation(raw)
        return self._last_obs, info

    def step(self, action):
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        raw, success, done, info = self._env.step(a.tolist())
        obs = self._observation(raw)
        self._last_obs = obs
        terminated = bool(done and success)
        truncated = bool(done and not success)
        return obs, 1.0 if terminated else 0.0, terminated, truncated, info

    def render(self):
        """The operator view (640x480 RGB) when ``render_mode="rgb_array"``."""
        if self.render_mode != "rgb_array":
            return None
        return np.frombuffer(self._env.render(), np.uint8).reshape(480, 640, 3).copy()
