"""vril's LeRobot export, checked with the real `lerobot` package (0.4.4) in its own
virtual environment: run by `app/tests/python_package.rs`.

Usage: test_lerobot.py DATASET_DIR EXPORT_DIR SCRATCH_DIR
(DATASET_DIR: a few scripted episodes `vril demo` recorded; EXPORT_DIR: what `vril export
lerobot DATASET_DIR EXPORT_DIR --repo-id vril/test` wrote)
"""

import os
import subprocess
import sys

import numpy as np
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset

import vril

DATASET, OUT, SCRATCH = sys.argv[1], sys.argv[2], sys.argv[3]
ACT = os.path.join(SCRATCH, "act")


def test_lerobotdataset_opens_the_export_and_its_frames_are_vrils_episodes():
    assert not os.path.exists(OUT + ".partial")
    ds = LeRobotDataset("vril/test", root=OUT)
    assert ds.meta.info["codebase_version"] == "v3.0"
    assert ds.fps == 10
    episodes = list(vril.read_dataset(DATASET))
    assert ds.meta.total_episodes == len(episodes)
    assert len(ds) == sum(e["ticks"] for e in episodes)
    text = vril.task_info(episodes[0]["task"])["description"]
    index = 0
    for e_i, ep in enumerate(episodes):
        meta = ds.meta.episodes[e_i]
        assert (meta["dataset_from_index"], meta["dataset_to_index"]) == (index, index + ep["ticks"])
        for t in range(ep["ticks"]):
            f = ds[index]
            assert int(f["episode_index"]) == e_i and int(f["frame_index"]) == t
            assert abs(float(f["timestamp"]) - 0.1 * t) < 1e-4, (e_i, t, f["timestamp"])
            assert f["task"] == text
            rgb = (f["observation.images.head"] * 255.0).round().to(torch.uint8)
            assert torch.equal(rgb.permute(1, 2, 0), torch.from_numpy(ep["rgb"][t].copy())), (e_i, t)
            np.testing.assert_array_equal(f["observation.depth"].numpy(), ep["depth"][t])
            state = np.concatenate([ep["gripper_history"][t].reshape(-1), [ep["gripper_closed"][t]]])
            np.testing.assert_allclose(f["observation.state"].numpy(), state, atol=1e-7)
            np.testing.assert_allclose(f["action"].numpy(), ep["action"][t], atol=1e-7)
            index += 1


def test_a_lerobot_act_policy_trains_on_the_export():
    out = ACT
    r = subprocess.run(
        [os.path.join(os.path.dirname(sys.executable), "lerobot-train"),
         "--dataset.repo_id=vril/test", f"--dataset.root={OUT}", "--policy.type=act",
         "--policy.device=cpu", "--policy.push_to_hub=false",
         "--policy.pretrained_backbone_weights=null", "--policy.chunk_size=10",
         "--policy.n_action_steps=10", "--steps=4", "--save_freq=4", "--batch_size=2",
         "--num_workers=0", "--log_freq=1", "--eval_freq=0", "--wandb.enable=false",
         f"--output_dir={out}"],
        capture_output=True, text=True, env={**os.environ, "HF_HUB_OFFLINE": "1"},
    )
    log = r.stdout + r.stderr
    assert r.returncode == 0, log[-3000:]
    losses = [float(w.split(":")[1]) for w in log.split() if w.startswith("loss:")]
    assert len(losses) == 4 and all(np.isfinite(losses)), log[-3000:]
    assert "End of training" in log


def test_the_act_policy_is_judged_by_vril_evaluate_and_its_actions_replay_to_the_same_report():
    from vril.lerobot import LeRobotPolicy

    act = LeRobotPolicy(os.path.join(ACT, "checkpoints", "last", "pretrained_model"), "reaching")
    actions = []

    def recorded(obs):
        a = act(obs)
        assert a.shape == (7,) and np.isfinite(a).all(), a
        actions.append(a)
        return a

    report = vril.evaluate(recorded, "reaching", episodes=2, split="test", seed=0,
                           reset=act.reset, name="lerobot-act")
    s = report["summary"]
    assert report["complete"] and len(report["results"]) == 2 == s["episodes"]
    assert s["successes"] + sum(1 for r in report["results"] if not r["success"]) == 2
    assert len(actions) == 2 * 100, len(actions)  # every tick of both episodes
    # The same actions, replayed without the network, give the same report.
    replay = iter(actions)
    again = vril.evaluate(lambda obs: next(replay), "reaching", episodes=2, split="test",
                          seed=0, name="lerobot-act")
    assert again["results"] == report["results"] and again["summary"] == s


if __name__ == "__main__":
    tests = [
        test_lerobotdataset_opens_the_export_and_its_frames_are_vrils_episodes,
        test_a_lerobot_act_policy_trains_on_the_export,
        test_the_act_policy_is_judged_by_vril_evaluate_and_its_actions_replay_to_the_same_report,
    ]
    for t in tests:
        t()
        print(f"ok {t.__name__}", flush=True)
    print(f"{len(tests)} passed")
