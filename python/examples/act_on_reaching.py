"""vril and LeRobot end to end, nothing by hand: scripted reaching demonstrations,
exported as a LeRobot dataset, LeRobot's ACT trained on them, and vril's report of that
policy on vril's test split (the same report `vril eval` writes for vril's own policy).

Run it in a Python with `lerobot` (0.4.4) and `vril` (`pip install ./python`), with the
`vril` binary on PATH (`cargo build -p vril`):

    python python/examples/act_on_reaching.py --demos 200 --steps 20000 --episodes 50 --out /tmp/act

The defaults are a smoke run (a few minutes on a 2-core CPU); the paper-sized run above
takes hours on a CPU.
"""

import argparse
import json
import os
import subprocess

import vril
from vril.lerobot import LeRobotPolicy

p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
p.add_argument("--demos", type=int, default=4)
p.add_argument("--steps", type=int, default=10)
p.add_argument("--episodes", type=int, default=2)
p.add_argument("--out", default="/tmp/vril-act")
args = p.parse_args()
os.makedirs(args.out, exist_ok=True)
demos, export, train = (os.path.join(args.out, d) for d in ("demos", "lerobot", "act"))

# 1. Demonstrations (vril's scripted operator) and 2. the LeRobot dataset.
subprocess.run(["vril", "demo", "--task", "reaching", "--episodes", str(args.demos), "--out", demos], check=True)
if not os.path.exists(export):
    vril.lerobot.export(demos, export, repo_id="vril/reaching")
# 3. LeRobot trains its ACT on it.
if not os.path.exists(train):
    subprocess.run(
        ["lerobot-train", "--dataset.repo_id=vril/reaching", f"--dataset.root={export}",
         "--policy.type=act", "--policy.push_to_hub=false", "--policy.pretrained_backbone_weights=null",
         f"--steps={args.steps}", f"--save_freq={args.steps}", "--num_workers=2", "--eval_freq=0",
         "--wandb.enable=false",
         f"--output_dir={train}"],
        check=True, env={**os.environ, "HF_HUB_OFFLINE": "1"},
    )
# 4. vril judges it on its test split.
act = LeRobotPolicy(os.path.join(train, "checkpoints", "last", "pretrained_model"), "reaching")
report = vril.evaluate(act, "reaching", episodes=args.episodes, split="test", reset=act.reset, name=train)
with open(os.path.join(args.out, "report.json"), "w") as f:
    json.dump(report, f, indent=2)
s = report["summary"]
print(f"LeRobot ACT on vril reaching: {s['successes']}/{s['episodes']} "
      f"(Wilson {100 * s['wilson_95'][0]:.0f}-{100 * s['wilson_95'][1]:.0f} %), failures {s['failure_modes']}")
