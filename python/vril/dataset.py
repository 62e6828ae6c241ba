"""vril's datasets from Python: ``read_dataset(dir)`` and ``read_episode(path)``, through
the reader vril trains from (every chunk's CRC checked; a corrupt file raises a
``ValueError`` that names it).

An episode is a dict: ``task``, ``split``, ``seed``, ``operator`` (``scripted``,
``person`` or ``policy``), ``success``, ``failures``, ``detail`` and per tick, at 10 Hz:
``rgb`` (uint8 T x 120 x 160 x 3), ``depth`` (float32 T x 120 x 160, metres, 0 without
a return), ``gripper_history`` (float32 T x 5 x 9), ``gripper_closed`` (bool T),
``action`` (float32 T x 7: the control ``u_t`` that tick), ``timestamp`` (float64 T,
seconds from the episode's start) and ``source`` (who was in control that tick).
"""

from __future__ import annotations

import json
import os
from typing import Any, Iterator

import numpy as np

from vril import _native

TICK_S = 0.1


def read_episode(path: str | os.PathLike) -> dict[str, Any]:
    """One episode file (see the module)."""
    raw = _native.read_episode(os.fspath(path))
    t = raw["ticks"]
    h, w = raw["frame_shape"]
    raw["rgb"] = np.frombuffer(raw["rgb"], np.uint8).reshape(t, h, w, 3)
    raw["depth"] = np.frombuffer(raw["depth"], "<f4").reshape(t, h, w)
    raw["gripper_history"] = np.frombuffer(raw["gripper_history"], "<f4").reshape(t, 5, 9)
    raw["action"] = np.frombuffer(raw["action"], "<f4").reshape(t, 7)
    raw["gripper_closed"] = np.asarray(raw["gripper_closed"], bool)
    raw["timestamp"] = np.arange(t, dtype=np.float64) * TICK_S
    return raw


class Dataset:
    """A vril dataset directory: its manifest, and its episodes read on demand."""

    def __init__(self, path: str | os.PathLike):
        self.path = os.fspath(path)
        self.manifest = json.loads(_native.read_manifest(self.path))
        self.task: str = self.manifest["task"]
        self.entries: list[dict[str, Any]] = self.manifest["episodes"]

    def __len__(self) -> int:
        return len(self.entries)

    def __getitem__(self, i: int) -> dict[str, Any]:
        return read_episode(os.path.join(self.path, self.entries[i]["file"]))

    def __iter__(self) -> Iterator[dict[str, Any]]:
        return (self[i] for i in range(len(self)))


def read_dataset(path: str | os.PathLike) -> Dataset:
    """The dataset at ``path`` (``vril demo --out``, ``vril teleop``'s, ``vril eval --record``'s)."""
    return Dataset(path)
