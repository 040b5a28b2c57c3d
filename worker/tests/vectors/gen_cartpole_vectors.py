#!/usr/bin/env python3
"""Generates classic_cartpole.json: reference trajectories of the standard classic-control
cart-pole (gymnasium's CartPoleEnv, Barto, Sutton & Anderson 1983, "euler" kinematics).

Runs gymnasium's own `CartPoleEnv.step` for several initial states and force sequences.
gymnasium's action is a direction; a continuous force f is given as `force_mag = |f|` with
action 1 (right) for f >= 0 and 0 (left) otherwise, which is exactly its force expression.
The Rust test `worker/tests/classic_vectors.rs` replays every case and compares each step.

Usage: pip install gymnasium && python3 worker/tests/vectors/gen_cartpole_vectors.py
"""
import json
import math
import pathlib
import random

import gymnasium
import numpy as np
from gymnasium.envs.classic_control.cartpole import CartPoleEnv

STEPS = 300


def forces(kind, rng):
    if kind == "zero":
        return [0.0] * STEPS
    if kind == "right":
        return [10.0] * STEPS
    if kind == "left":
        return [-10.0] * STEPS
    if kind == "alternate":
        return [10.0 if k % 2 == 0 else -10.0 for k in range(STEPS)]
    if kind == "bang-bang":  # Barto's fixed +-10 N, a random direction each step
        return [rng.choice([-10.0, 10.0]) for _ in range(STEPS)]
    if kind == "uniform":  # continuous forces, the case our actions produce
        return [rng.uniform(-25.0, 25.0) for _ in range(STEPS)]
    if kind == "sine":
        return [7.5 * math.sin(0.37 * k) for k in range(STEPS)]
    raise ValueError(kind)


# A stabilising linear state feedback, so some cases run the whole horizon. The cart-pole is
# unstable in open loop: replaying recorded forces would grow last-bit differences in sin/cos
# exponentially, so the Rust test recomputes this force from its own state (closed loop).
FEEDBACK = [1.0, 2.0, 30.0, 5.0]


def feedback(state):
    return sum(k * v for k, v in zip(FEEDBACK, state))


def run(env, initial, fs):
    env.reset(seed=0)
    env.state = np.array(initial, dtype=np.float64)
    steps = []
    for k in range(STEPS):
        f = fs[k] if fs is not None else feedback(env.state)
        env.force_mag = abs(f)
        _, _, terminated, _, _ = env.step(1 if f >= 0 else 0)
        steps.append({"force": f, "state": [float(v) for v in env.state], "terminated": bool(terminated)})
        if terminated:
            break
    return steps


def main():
    rng = random.Random(1983)
    env = CartPoleEnv()
    assert env.kinematics_integrator == "euler"
    initials = [
        [0.0, 0.0, 0.0, 0.0],
        [0.01, -0.02, 0.03, -0.04],
        [-0.5, 0.3, -0.1, 0.2],
        [1.2, -0.4, 0.15, -0.3],
        [rng.uniform(-0.05, 0.05) for _ in range(4)],
    ]
    kinds = ["zero", "right", "left", "alternate", "bang-bang", "uniform", "sine", "feedback"]
    cases = []
    for i, initial in enumerate(initials):
        for kind in kinds:
            fs = None if kind == "feedback" else forces(kind, rng)
            case = {"name": f"initial{i}-{kind}", "initial": initial, "closed_loop": fs is None}
            case["steps"] = run(env, initial, fs)
            cases.append(case)
    out = {
        "generator": "worker/tests/vectors/gen_cartpole_vectors.py",
        "gymnasium": gymnasium.__version__,
        "model": {
            "gravity": env.gravity,
            "masscart": env.masscart,
            "masspole": env.masspole,
            "length": env.length,
            "tau": env.tau,
            "theta_threshold_radians": env.theta_threshold_radians,
            "x_threshold": env.x_threshold,
        },
        "feedback_gains": FEEDBACK,
        "cases": cases,
    }
    path = pathlib.Path(__file__).with_name("classic_cartpole.json")
    path.write_text(json.dumps(out, indent=1) + "\n")
    print(f"{path}: {len(cases)} cases, {sum(len(c['steps']) for c in cases)} steps")


if __name__ == "__main__":
    main()
