"""A vril dataset as a LeRobot dataset (LeRobotDataset v3.0), written by LeRobot's own
writer (``LeRobotDataset.create``, ``add_frame``, ``save_episode``, ``finalize``), so the
files are what LeRobot itself records: parquet frames, per-episode metadata, tasks and
stats under ``meta/``.

Per frame, at vril's 10 Hz:

- ``observation.images.head``: the head camera's RGB (120x160x3; an ``image`` feature,
  stored losslessly);
- ``observation.depth``: its metric depth (float32 120x160, metres, 0 without a return);
- ``observation.state``: the gripper-point history ``p_{t-4:t}`` (45, newest first) and
  the gripper state (1 closed);
- ``action``: the control ``u_t`` (angular and linear velocity of the target in the base
  frame, then the gripper);
- ``task``: the task's description; timestamps are the tick times (0.1 s apart).

Needs the ``lerobot`` package (0.4.4 on Python 3.11): ``python -m vril export-lerobot
DATASET OUT [--repo-id NAME]``, or ``vril export lerobot`` with ``--python``.
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

from vril import _native
from vril.dataset import read_dataset

FPS = 10
AXES = ["x", "y", "z"]
STATE_NAMES = [
    f"p{tick}_{point}_{axis}" for tick in range(5) for point in range(3) for axis in AXES
] + ["gripper_closed"]
ACTION_NAMES = ["omega_x", "omega_y", "omega_z", "v_x", "v_y", "v_z", "gripper"]


def features(height: int = 120, width: int = 160) -> dict:
    """The LeRobot features of an export."""
    return {
        "observation.images.head": {
            "dtype": "image",
            "shape": (height, width, 3),
            "names": ["height", "width", "channels"],
        },
        "observation.depth": {
            "dtype": "float32",
            "shape": (height, width),
            "names": ["height", "width"],
        },
        "observation.state": {
            "dtype": "float32",
            "shape": (len(STATE_NAMES),),
            "names": STATE_NAMES,
        },
        "action": {"dtype": "float32", "shape": (len(ACTION_NAMES),), "names": ACTION_NAMES},
    }


def state(episode: dict, t: int) -> np.ndarray:
    """``observation.state`` of tick ``t``."""
    return np.concatenate(
        [
            episode["gripper_history"][t].reshape(-1),
            np.asarray([float(episode["gripper_closed"][t])], np.float32),
        ]
    ).astype(np.float32)


def export(dataset_dir: str, out: str, repo_id: str | None = None, successes_only: bool = True):
    """Writes the dataset at ``dataset_dir`` as a LeRobot dataset under ``out`` (which
    must not exist), built in ``OUT.partial`` and renamed when whole, so an interrupted
    export never looks finished. Failed episodes are left out unless ``successes_only``
    is false. Returns ``(episodes, frames, codebase_version, repo_id)``."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    data = read_dataset(dataset_dir)
    if os.path.exists(out):
        raise FileExistsError(f"{out} exists: a LeRobot export goes into a new directory")
    partial = out.rstrip("/") + ".partial"
    if os.path.exists(partial):
        import shutil

        shutil.rmtree(partial)
    entries = [e for e in data.entries if e["success"] or not successes_only]
    if not entries:
        raise ValueError(f"{dataset_dir} has no episodes to export")
    text = _native.task_info(data.task)["description"]
    first = data[data.entries.index(entries[0])]
    h, w = first["frame_shape"]
    ds = LeRobotDataset.create(
        repo_id=repo_id or f"vril/{data.task}",
        fps=FPS,
        features=features(h, w),
        root=partial,
        robot_type="vril-pr2-like",
        use_videos=False,
    )
    for entry in entries:
        ep = data[data.entries.index(entry)]
        for t in range(ep["ticks"]):
            ds.add_frame(
                {
                    "observation.images.head": np.ascontiguousarray(ep["rgb"][t]),
                    "observation.depth": np.ascontiguousarray(ep["depth"][t], np.float32),
                    "observation.state": state(ep, t),
                    "action": np.ascontiguousarray(ep["action"][t], np.float32),
                    "task": text,
                }
            )
        ds.save_episode()
    ds.finalize()
    summary = (ds.meta.total_episodes, ds.meta.total_frames, ds.meta.info["codebase_version"], ds.repo_id)
    os.rename(partial, out)
    return summary


class LeRobotPolicy:
    """A policy LeRobot trained on an export (``lerobot-train``'s
    ``OUTPUT/checkpoints/last/pretrained_model``) as a vril policy: a callable from vril's
    observation to the 7-number control, with LeRobot's own pre- and post-processors
    (normalisation with the export's stats) around ``select_action``. Pass
    ``reset=policy.reset`` to ``vril.evaluate`` so its action queue starts empty each
    episode."""

    def __init__(self, pretrained: str, task: str):
        import torch
        from lerobot.configs.policies import PreTrainedConfig
        from lerobot.policies.factory import get_policy_class, make_pre_post_processors

        self._torch = torch
        config = PreTrainedConfig.from_pretrained(pretrained)
        config.device = "cpu"
        self.policy = get_policy_class(config.type).from_pretrained(pretrained, config=config)
        self.policy.eval()
        self.pre, self.post = make_pre_post_processors(
            policy_cfg=config,
            pretrained_path=pretrained,
            preprocessor_overrides={"device_processor": {"device": "cpu"}},
        )
        self.text = _native.task_info(task)["description"]

    def reset(self) -> None:
        self.policy.reset()

    def __call__(self, obs: dict) -> np.ndarray:
        torch = self._torch
        state = np.concatenate(
            [np.asarray(obs["gripper_history"], np.float32).reshape(-1),
             np.asarray([float(obs["gripper_closed"])], np.float32)]
        )
        batch = {
            "observation.images.head": torch.from_numpy(obs["rgb"].copy())
            .permute(2, 0, 1)
            .float()
            .div(255.0)
            .unsqueeze(0),
            "observation.depth": torch.from_numpy(np.asarray(obs["depth"], np.float32)).unsqueeze(0),
            "observation.state": torch.from_numpy(state).unsqueeze(0),
            "task": [self.text],
        }
        with torch.inference_mode():
            action = self.post(self.policy.select_action(self.pre(batch)))
        return action.reshape(-1).cpu().numpy().astype(np.float64)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m vril export-lerobot", description=__doc__.splitlines()[0]
    )
    p.add_argument("dataset", help="a vril dataset directory")
    p.add_argument("out", help="the LeRobot dataset's root (a new directory)")
    p.add_argument("--repo-id", help="its repo id (default: vril/TASK)")
    p.add_argument("--with-failures", action="store_true", help="export failed episodes too")
    args = p.parse_args(argv)
    episodes, frames, version, repo_id = export(
        args.dataset, args.out, args.repo_id, successes_only=not args.with_failures
    )
    print(
        f"{args.out}: {episodes} episodes, {frames} frames at {FPS} Hz, "
        f"LeRobotDataset {version} ({repo_id})"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
