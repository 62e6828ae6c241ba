"""PyTorch peer of vril's policy network, for `vril bench learn` (ratio = vril / PyTorch).

The team's reference (shared/bench/torch_policy_ref.py, the paper's network) with the
`small` configuration added, so both of vril's configurations have a peer:

  paper: 160x120 input, RGB conv 7x7/2 x64, depth conv 7x7/2 x16, two 5x5 convs of 32,
         spatial soft-argmax (32 points), aux heads (FC 100: p_t 9, p_T 9, object 3) fed
         into the control head (FC 100 -> 6 + 1 logit).
  small: the frame averaged 2x2 to 80x60, 16 RGB and 8 depth filters, 5x5 convs of 16,
         aux heads of 50, the same control head.

Timed as vril times itself: one Adam step at batch 64 (after one warm-up step), batch-1
inference. Prints one JSON line.

    python torch_policy_ref.py --config paper --threads 2
"""
import argparse, json, statistics, sys, time

import torch
import torch.nn as nn
import torch.nn.functional as F

CONFIGS = {
    "paper": dict(h=120, w=160, rgb=64, dep=16, conv=32, aux=100),
    "small": dict(h=60, w=80, rgb=16, dep=8, conv=16, aux=50),
}


class SpatialSoftArgmax(nn.Module):
    def forward(self, x):
        n, c, h, w = x.shape
        p = F.softmax(x.reshape(n, c, h * w), dim=-1).reshape(n, c, h, w)
        ys = torch.linspace(-1, 1, h, device=x.device)
        xs = torch.linspace(-1, 1, w, device=x.device)
        ex = (p.sum(2) * xs).sum(-1)
        ey = (p.sum(3) * ys).sum(-1)
        return torch.cat([ex, ey], 1)


class Policy(nn.Module):
    def __init__(s, c):
        super().__init__()
        s.rgb = nn.Conv2d(3, c["rgb"], 7, 2)
        s.dep = nn.Conv2d(1, c["dep"], 7, 2)
        s.c2 = nn.Conv2d(c["rgb"] + c["dep"], c["conv"], 5)
        s.c3 = nn.Conv2d(c["conv"], c["conv"], 5)
        s.ssm = SpatialSoftArgmax()
        f = 2 * c["conv"]
        s.aux = nn.ModuleList(
            [nn.Sequential(nn.Linear(f, c["aux"]), nn.ReLU(), nn.Linear(c["aux"], k)) for k in (9, 9, 3)]
        )
        s.ctl = nn.Sequential(nn.Linear(45 + f + 21, 100), nn.ReLU(), nn.Linear(100, 7))

    def forward(s, rgb, depth, pts):
        x = torch.cat([F.relu(s.rgb(rgb)), F.relu(s.dep(depth))], 1)
        f = s.ssm(F.relu(s.c3(F.relu(s.c2(x)))))
        aux = [a(f) for a in s.aux]
        return s.ctl(torch.cat([pts, f] + aux, 1)), aux


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--config", choices=CONFIGS, default="paper")
    ap.add_argument("--threads", type=int, default=torch.get_num_threads())
    ap.add_argument("--steps", type=int, default=5)
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    torch.manual_seed(0)
    c = CONFIGS[a.config]
    b = 64
    m = Policy(c)
    opt = torch.optim.Adam(m.parameters(), 1e-3, eps=1e-8)
    rgb = torch.rand(b, 3, c["h"], c["w"])
    dep = torch.rand(b, 1, c["h"], c["w"])
    pts = torch.rand(b, 45)
    u = torch.rand(b, 7)
    lab = [torch.rand(b, k) for k in (9, 9, 3)]

    def step():
        out, aux = m(rgb, dep, pts)
        loss = (
            0.01 * F.mse_loss(out[:, :6], u[:, :6])
            + F.l1_loss(out[:, :6], u[:, :6])
            + 0.01 * F.binary_cross_entropy_with_logits(out[:, 6], (u[:, 6] > 0.5).float())
            + 1e-4 * sum(F.mse_loss(x, l) for x, l in zip(aux, lab))
        )
        opt.zero_grad()
        loss.backward()
        opt.step()

    step()
    times = []
    for _ in range(a.steps):
        t = time.perf_counter()
        step()
        times.append(time.perf_counter() - t)
    train = statistics.median(times)
    m.eval()
    with torch.no_grad():
        r1, d1, p1 = rgb[:1], dep[:1], pts[:1]
        for _ in range(3):
            m(r1, d1, p1)
        inf = []
        for _ in range(30):
            t = time.perf_counter()
            m(r1, d1, p1)
            inf.append(time.perf_counter() - t)
    print(json.dumps({
        "torch": torch.__version__,
        "config": a.config,
        "threads": a.threads,
        "train_step_b64_s": train,
        "samples_per_s": b / train,
        "infer_b1_ms": statistics.median(inf) * 1e3,
    }))


if __name__ == "__main__":
    sys.exit(main())
