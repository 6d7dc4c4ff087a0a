#!/usr/bin/env python
"""Architecture check behind the Diffusion Policy's CPU recipe: the DP's denoising transformer
and the MLP as plain regressors of the action chunk (no diffusion), on PushT's 200 expert
demonstrations in T2 (T_X = 2, T_A = 16, min-max normalised as the DP normalises).

The transformer gets a zero "noisy" chunk at diffusion step 0, so only its observation path can
explain the target; the MLP is the paper's 5 x 512. Prints the training MSE (normalised units,
on the first 4,000 windows) and its RMS in px five times over the run.

    python scripts/dp_regressor_check.py --network mlp
    python scripts/dp_regressor_check.py --network transformer --layers 4 --width 64 [--cond-layers 2]
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace
from pathlib import Path

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--network", choices=("mlp", "transformer"), required=True)
    ap.add_argument("--layers", type=int, default=4)
    ap.add_argument("--width", type=int, default=64)
    ap.add_argument("--cond-layers", type=int, default=0)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--data", type=Path, default=Path("data/rust-pusht-200-0.mcap"))
    args = ap.parse_args()

    import torch
    from pst.data.windows import make_dataset
    from pst.policies import DiffusionConfig, Normalizer, make_policy
    from pst.tasks import get_task

    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    task = get_task("rust-pusht")
    episodes = task.load_demos(200, 0, args.data) if args.data.exists() else task.record_demos(200, 0, args.data)
    data = make_dataset(episodes, task.problem_space("T2", None, 2, 16))
    x_norm, y_norm = Normalizer.fit(data.x, "minmax"), Normalizer.fit(data.y, "minmax")
    x = x_norm.normalize(torch.from_numpy(data.x).float())
    y = y_norm.normalize(torch.from_numpy(data.y).float())
    d_in, chunk, d_out = x.shape[1], y.shape[1], y.shape[2]
    if args.network == "mlp":
        layers = [torch.nn.Linear(d_in, 512), torch.nn.ReLU()]
        for _ in range(4):
            layers += [torch.nn.Linear(512, 512), torch.nn.ReLU()]
        net = torch.nn.Sequential(*layers, torch.nn.Linear(512, chunk * d_out))

        def predict(xb):
            return net(xb).view(-1, chunk, d_out)
    else:
        cfg = replace(
            DiffusionConfig(),
            n_layers=args.layers,
            d_model=args.width,
            attn_dropout=0.0,
            n_cond_layers=args.cond_layers,
        )
        net = make_policy(cfg, d_in, d_out).model

        def predict(xb):
            zeros = torch.zeros(xb.shape[0], chunk, d_out)
            return net(zeros, torch.zeros(xb.shape[0], dtype=torch.long), xb.view(-1, 2, d_in // 2))

    opt = torch.optim.AdamW(net.parameters(), lr=args.lr, weight_decay=1e-3)
    px_per_unit = 1.0 / y_norm.scale.mean().item()
    t0 = time.time()
    for step in range(1, args.steps + 1):
        idx = torch.randint(0, len(x), (128,))
        loss = ((predict(x[idx]) - y[idx]) ** 2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        if step % (args.steps // 5) == 0:
            with torch.no_grad():
                mse = ((predict(x[:4000]) - y[:4000]) ** 2).mean().item()
            print(
                f"{args.network} step {step}: train MSE {mse:.5f} (RMS {np.sqrt(mse) * px_per_unit:.1f} px), {time.time() - t0:.0f} s",
                flush=True,
            )


if __name__ == "__main__":
    main()
