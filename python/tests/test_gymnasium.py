"""The vril package's behaviour from Python, run by `app/tests/python_package.rs`
(`scripts/test` installs the package into its virtual environment first).

Usage: test_gymnasium.py VRIL_BINARY SCRATCH_DIR
"""

import glob
import json
import os
import subprocess
import sys

import gymnasium as gym
import numpy as np
from gymnasium.utils.env_checker import check_env
from google.protobuf.json_format import MessageToDict
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

import vril

VRIL, SCRATCH = sys.argv[1], sys.argv[2]


def read_episode(path):
    """Per tick: the RGB frame, the gripper-point history and the control, as recorded."""
    rgb, history, control = [], [], []
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, channel, _, msg in reader.iter_decoded_messages(
            topics=["/camera/rgb", "/vril/gripper_points", "/vril/control"]
        ):
            if channel.topic == "/camera/rgb":
                rgb.append(np.frombuffer(msg.data, np.uint8).reshape(msg.height, msg.width, 3))
            elif channel.topic == "/vril/gripper_points":
                history.append(np.asarray(msg.history, np.float64).reshape(5, 9))
            else:
                d = MessageToDict(msg, preserving_proto_field_name=True)
                control.append(
                    [*d.get("omega", [0, 0, 0]), *d.get("v", [0, 0, 0]), float(d.get("g", 0.0))]
                )
    return rgb, history, control


def test_every_task_is_registered_and_passes_gymnasiums_checker():
    assert len(vril.ENV_IDS) == 10, vril.ENV_IDS
    for env_id in vril.ENV_IDS:
        env = gym.make(env_id, render_mode="rgb_array")
        check_env(env.unwrapped, skip_render_check=False)
        env.reset(seed=1)
        frame = env.render()
        assert frame.shape == (480, 640, 3) and frame.dtype == np.uint8, env_id
        assert frame.std() > 5.0, f"{env_id}: the operator view is blank"
        env.close()


def test_reset_gives_the_state_and_frames_vril_records_and_a_replayed_demonstration_succeeds():
    out = os.path.join(SCRATCH, "demo")
    subprocess.run(
        [VRIL, "demo", "--task", "reaching", "--split", "test", "--seed", "7",
         "--episodes", "1", "--jobs", "1", "--out", out],
        check=True, capture_output=True,
    )
    (path,) = glob.glob(os.path.join(out, "*.mcap"))
    rgb, history, control = read_episode(path)
    seed = int(os.path.basename(path).split("-")[-1].split(".")[0])
    env = gym.make("vril/Reaching-v0")
    obs, info = env.reset(seed=seed, options={"split": "test"})
    assert info["seed"] == seed and info["split"] == "test"
    # The very frame and gripper points vril's own recording saw at tick 0.
    assert np.array_equal(obs["rgb"], rgb[0]), "the first frame differs from vril demo's"
    np.testing.assert_allclose(obs["gripper_history"], history[0], atol=1e-6)
    # The demonstration's controls, replayed open-loop through the environment, then a
    # hold: the task's judge passes it, and success is terminal with reward 1.
    steps, total = 0, 0.0
    terminated = truncated = False
    while not (terminated or truncated):
        u = control[steps] if steps < len(control) else [0, 0, 0, 0, 0, 0, control[-1][6]]
        obs, reward, terminated, truncated, info = env.step(np.asarray(u, np.float32))
        total += reward
        steps += 1
        if steps < len(rgb):
            assert np.array_equal(obs["rgb"], rgb[steps]) or steps > 3, (
                f"tick {steps}: the replay's frame left the recording's at once"
            )
    assert steps == env.unwrapped.time_limit_ticks
    assert terminated and not truncated and total == 1.0, info
    assert info["success"] and info["failure_modes"] == [], info


def test_doing_nothing_fails_with_the_tasks_own_failure_name():
    env = gym.make("vril/Grasping-v0")
    env.reset(seed=3, options={"split": "test"})
    done = False
    while not done:
        _, reward, terminated, truncated, info = env.step(np.zeros(7, np.float32))
        done = terminated or truncated
    assert truncated and not terminated and reward == 0.0
    assert info["failure_modes"] == ["did not close the gripper"], info
    assert info["governor"]["rejected_non_finite"] == 0


def test_bad_input_raises_python_errors_that_name_the_thing():
    def raises(kind, needle, f):
        try:
            f()
        except kind as e:
            assert needle in str(e), f"{e!r} does not say {needle!r}"
            return
        raise AssertionError(f"no {kind.__name__} ({needle})")

    raises(ValueError, "grasping", lambda: vril.VrilEnv("grasp"))
    env = vril.VrilEnv("reaching")
    raises(RuntimeError, "reset()", lambda: env.step(np.zeros(7)))
    env.reset(seed=0)
    raises(ValueError, "action[3] is NaN", lambda: env.step([0, 0, 0, float("nan"), 0, 0, 0]))
    raises(ValueError, "7 numbers", lambda: env.step([0.0, 0.0]))
    raises(ValueError, "split", lambda: env.reset(seed=0, options={"split": "val"}))
    # The NaN did not reach the world: the episode goes on.
    obs, *_ = env.step(np.zeros(7))
    assert np.isfinite(obs["gripper_history"]).all()


def test_evaluate_reports_as_vril_eval_does_and_vril_eval_merge_reads_it():
    stand_still = lambda obs: [0, 0, 0, 0, 0, 0, obs["gripper_closed"]]  # noqa: E731
    report = vril.evaluate(stand_still, "reaching", episodes=3, split="test", seed=4,
                           name="stand-still")
    s = report["summary"]
    assert [r["seed"] for r in report["results"]] == [4, 5, 6]
    assert s["episodes"] == 3 and s["successes"] == 0 and s["success_rate"] == 0.0
    lo, hi = s["wilson_95"]
    assert lo == 0.0 and abs(hi - 1.96**2 / (3 + 1.96**2)) < 1e-3, s  # Wilson, 0 of 3
    assert all(r["length_ticks"] == 0 for r in report["results"]), "it never moved"
    assert sum(s["failure_modes"].values()) + s["unexplained_failures"] >= 3, s
    path = os.path.join(SCRATCH, "python-report.json")
    with open(path, "w") as f:
        json.dump(report, f)
    merged_path = os.path.join(SCRATCH, "merged-report.json")
    subprocess.run([VRIL, "eval", "merge", path, "--report", merged_path],
                   check=True, capture_output=True)
    with open(merged_path) as f:
        merged = json.load(f)
    assert merged["summary"] == s, (merged["summary"], s)
    assert merged["results"] == report["results"]
    assert merged["complete"]
    # The command-line form gives the same verdicts.
    with open(os.path.join(SCRATCH, "still_policy.py"), "w") as f:
        f.write("def act(obs):\n    return [0, 0, 0, 0, 0, 0, obs['gripper_closed']]\n")
    cli_path = os.path.join(SCRATCH, "cli-report.json")
    subprocess.run(
        [sys.executable, "-m", "vril", "evaluate", "still_policy:act", "--task", "reaching",
         "--episodes", "3", "--seed", "4", "--report", cli_path],
        check=True, capture_output=True, env={**os.environ, "PYTHONPATH": SCRATCH},
    )
    with open(cli_path) as f:
        assert json.load(f)["results"] == report["results"]


def test_a_vector_of_environments_in_processes_steps_as_the_single_ones_do():
    envs = gym.make_vec("vril/Pushing-v0", num_envs=2, vectorization_mode="async")
    obs, info = envs.reset(seed=[5, 6], options={"split": "test"})
    u = np.tile(np.asarray([0, 0, 0, 0.05, 0.0, -0.02, 1], np.float32), (2, 1))
    for _ in range(3):
        obs, *_ = envs.step(u)
    envs.close()
    for i, seed in enumerate([5, 6]):
        env = gym.make("vril/Pushing-v0")
        env.reset(seed=seed, options={"split": "test"})
        for _ in range(3):
            single, *_ = env.step(u[i])
        assert np.array_equal(obs["rgb"][i], single["rgb"]), f"env {i}"
        assert np.array_equal(obs["gripper_history"][i], single["gripper_history"]), f"env {i}"


def test_seeded_resets_reproduce_and_splits_differ():
    env = vril.VrilEnv("pushing")
    a, _ = env.reset(seed=11, options={"split": "train"})
    b, _ = env.reset(seed=11, options={"split": "train"})
    c, _ = env.reset(seed=11, options={"split": "test"})
    assert all(np.array_equal(a[k], b[k]) for k in a)
    assert not np.array_equal(a["rgb"], c["rgb"])


if __name__ == "__main__":
    tests = [v for k, v in sorted(globals().items()) if k.startswith("test_")]
    for t in tests:
        t()
        print(f"ok {t.__name__}", flush=True)
    print(f"{len(tests)} passed")
