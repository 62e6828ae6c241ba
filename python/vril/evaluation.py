"""Any policy judged the way vril judges its own: ``vril.evaluate``.

``evaluate(policy, task, episodes=50, split="test", seed=0)`` runs ``policy`` (any
callable from an observation dict to a 7-number action) closed-loop on initial states
``seed .. seed + episodes - 1`` of ``split``, each to the task's time limit and then
through the task's own judge, and returns the report ``vril eval --report`` writes
(``vril eval merge`` reads it): every episode's verdict, k/n with the 95 % Wilson
interval, the failure modes by the task's own names and the mean length (the last tick
the policy moved the gripper or changed it). The summary is computed by the same code
``vril eval`` uses.

From a shell: ``python -m vril evaluate MODULE:CALLABLE --task grasping --report r.json``.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import platform
import sys
from typing import Any, Callable

import numpy as np

from vril import _native
from vril.envs import VrilEnv


def machine(adapter: str) -> dict[str, Any]:
    """The host as `vril eval` reports it (cpu, cores, memory_gib, os) and the adapter."""
    cpu = platform.processor() or "unknown"
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(
                (ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name")), cpu
            )
    except OSError:
        pass
    memory = 0.0
    try:
        with open("/proc/meminfo") as f:
            kb = next(int(ln.split()[1]) for ln in f if ln.startswith("MemTotal"))
            memory = round(kb / 1024 / 1024, 1)
    except (OSError, StopIteration, ValueError):
        pass
    return {
        "cpu": cpu,
        "cores": os.cpu_count() or 1,
        "memory_gib": memory,
        "os": f"{platform.system().lower()} {platform.release()}",
        "gpu": adapter,
    }


def evaluate(
    policy: Callable[[dict[str, Any]], Any],
    task: str,
    episodes: int = 50,
    split: str = "test",
    seed: int = 0,
    *,
    name: str | None = None,
    noise: bool = True,
    reset: Callable[[], None] | None = None,
) -> dict[str, Any]:
    """The report of ``policy`` on ``episodes`` seeded initial states (see the module).
    ``reset``, when given, is called before each episode (a policy with memory clears it
    there); ``name`` is the report's ``model``."""
    if episodes < 1:
        raise ValueError(f"episodes is {episodes} (at least 1)")
    env = VrilEnv(task, noise=noise)
    results = []
    for s in range(seed, seed + episodes):
        if reset is not None:
            reset()
        obs, _ = env.reset(seed=s, options={"split": split})
        while True:
            action = np.asarray(policy(obs), dtype=np.float64).reshape(-1)
            obs, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                break
        results.append(
            {
                "seed": s,
                "success": bool(info["success"]),
                "failures": list(info["failure_modes"]),
                "detail": info["verdict"],
                "length_ticks": int(info["active_ticks"]),
                "file": None,
            }
        )
    summary = json.loads(_native.summarise(json.dumps(results)))
    return {
        "model": name or getattr(policy, "__qualname__", type(policy).__name__),
        "task": task,
        "split": split,
        "first_seed": seed,
        "planned_episodes": episodes,
        "shards": [{"index": 0, "count": 1}],
        "results": results,
        "summary": summary,
        "complete": True,
        "model_info": None,
        "machine": machine(env._env.adapter),
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m vril evaluate", description=__doc__.splitlines()[0])
    p.add_argument("policy", help="MODULE:CALLABLE, a callable from an observation to an action")
    p.add_argument("--task", required=True)
    p.add_argument("--episodes", type=int, default=50)
    p.add_argument("--split", default="test", choices=["train", "test"])
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--report", help="write the JSON report here")
    args = p.parse_args(argv)
    module, _, attr = args.policy.partition(":")
    if not attr:
        p.error(f"policy {args.policy!r} is not MODULE:CALLABLE")
    policy = getattr(importlib.import_module(module), attr)
    report = evaluate(policy, args.task, args.episodes, args.split, args.seed, name=args.policy)
    s = report["summary"]
    lo, hi = s["wilson_95"]
    print(
        f"{args.task}: {s['successes']}/{s['episodes']} ({100 * s['success_rate']:.1f} %, "
        f"Wilson {100 * lo:.1f}-{100 * hi:.1f} %), mean length {s['mean_length_ticks']:.1f} ticks"
    )
    for mode, count in s["failure_modes"].items():
        print(f"  failure: {mode}: {count}")
    if args.report:
        with open(args.report, "w") as f:
            json.dump(report, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
