"""How far the warp engine (float32) drifts from C MuJoCo (float64): default-body episodes of each task
stepped side by side under the same random actions, the largest gap in observation and reward at
each control step over ``--episodes`` episodes (the episodes that ended on either side drop out).

    python benchmarks/warp_divergence.py [--json] [--steps 50] [--episodes 8] [--device cpu]
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from morphgen import tasks
from morphgen.rollout import warp_engine
from morphgen.tasks.stepping import OneByOne


def curve(name: str, steps: int, episodes: int, device: str) -> list[dict[str, float]]:
    """Per control step: the largest observation and reward gap over the episodes still running on both."""
    import torch  # after morphgen, which pins its kernels

    task = tasks.get(name)
    body = task.morphology(task.defaults)
    c = OneByOne([task.make_env(morphology=body) for _ in range(episodes)])
    w = warp_engine.DeviceEpisodes([task.make_env(morphology=body) for _ in range(episodes)], device)
    obs_c = np.zeros((episodes, task.obs_dim))
    seeds = list(range(episodes))
    c.reset(seeds, obs_c)
    w.reset(seeds, np.zeros((episodes, task.obs_dim)))
    rng = np.random.default_rng(0)
    running = np.ones(episodes, dtype=bool)
    alive = w.tensor(running, torch.bool)
    out = []
    for step in range(steps):
        actions = rng.uniform(-1, 1, (episodes, task.act_dim))
        (r_c, d_c), (obs_w, r_w, d_w) = c.step(actions, obs_c), w.step(w.tensor(actions), alive)
        if not running.any():
            break
        gap_obs = float(np.abs(obs_c - obs_w.cpu().numpy())[running].max())
        gap_reward = float(np.abs(r_c - r_w.cpu().numpy())[running].max())
        out.append({"step": step + 1, "episodes": int(running.sum()), "obs": gap_obs, "reward": gap_reward})
        running &= ~(d_c | d_w.cpu().numpy())
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--steps", type=int, default=50)
    parser.add_argument("--episodes", type=int, default=8)
    parser.add_argument("--device", choices=warp_engine.DEVICES)
    parser.add_argument("--tasks", default="walker2d,ant,hopper")
    args = parser.parse_args()
    device = args.device or warp_engine.default_device()
    result = {name: curve(name, args.steps, args.episodes, device) for name in args.tasks.split(",")}
    if args.json:
        print(json.dumps({"device": device, "curves": result}, indent=2))
        return
    for name, rows in result.items():
        print(f"{name} on warp's {device} device against C MuJoCo, default body, {args.episodes} episodes")
        for row in rows:
            if row["step"] in (1, 2, 5) or row["step"] % 10 == 0:
                gaps = f"obs {row['obs']:.1e}, reward {row['reward']:.1e}"
                print(f"  step {row['step']:>3}: {gaps} ({row['episodes']} running)")


if __name__ == "__main__":
    main()
