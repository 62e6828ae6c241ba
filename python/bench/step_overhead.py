"""What a step through Python costs beyond the same tick inside vril.

Runs TICKS ticks of a zero control on one task twice from the same seeded state: once
entirely inside Rust (`Env.bench_ticks`: integrate, govern, step the world, render the
next observation, what a tick of `vril eval` costs besides the policy) and once through
`gymnasium.make(...).step` (the same plus the action's conversion, the observation's
numpy arrays and the info dict). Prints a readable line and one JSON object with the
machine it ran on. A benchmark, not a test: rerun it on your machine.

Usage: python python/bench/step_overhead.py [--task reaching] [--ticks 60] [--repeats 5]
"""

import argparse
import json
import statistics
import time

import gymnasium as gym
import numpy as np

import vril
from vril.evaluation import machine


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--task", default="reaching")
    p.add_argument("--ticks", type=int, default=60)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()
    env = gym.make(vril.env_id(args.task))
    native, python = [], []
    zero = np.zeros(7, np.float32)
    for _ in range(args.repeats):
        env.reset(seed=args.seed, options={"split": "test"})
        native.append(env.unwrapped._env.bench_ticks(args.ticks) / args.ticks)
        env.reset(seed=args.seed, options={"split": "test"})
        t = time.perf_counter()
        for _ in range(args.ticks):
            env.step(zero)
        python.append((time.perf_counter() - t) / args.ticks)
    n_ms, p_ms = statistics.median(native) * 1e3, statistics.median(python) * 1e3
    overhead = p_ms / n_ms - 1.0
    report = {
        "task": args.task,
        "ticks": args.ticks,
        "repeats": args.repeats,
        "native_tick_ms": n_ms,
        "python_step_ms": p_ms,
        "overhead": overhead,
        "machine": machine(env.unwrapped._env.adapter),
        "vril": vril.__version__,
    }
    print(
        f"vril Python step on {args.task}: {p_ms:.2f} ms a step through gymnasium, "
        f"{n_ms:.2f} ms the same tick inside Rust: {overhead * 100:+.1f} % "
        f"(median of {args.repeats} x {args.ticks} ticks; {report['machine']['cpu']}, "
        f"{report['machine']['cores']} cores, {report['machine']['gpu']})"
    )
    print(json.dumps(report))


if __name__ == "__main__":
    main()
