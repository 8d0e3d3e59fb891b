"""Gymnasium side of benches/benches/envs.rs: steps/s with random actions and resets, one
thread, the method of ../shared/baselines/bench_envs.py (gym.make, action_space.sample()),
for Acrobot-v1, CartPole-v1 and Pendulum-v1.

    python benches/python/envs_gym.py [--repeats 7]
"""
import argparse, json, statistics, time
import gymnasium as gym

p = argparse.ArgumentParser()
p.add_argument("--repeats", type=int, default=7)
a = p.parse_args()

for name in ["Acrobot-v1", "CartPole-v1", "Pendulum-v1"]:
    env = gym.make(name)
    env.reset(seed=0)
    env.action_space.seed(0)

    def step():
        _, _, term, trunc, _ = env.step(env.action_space.sample())
        if term or trunc:
            env.reset()

    for _ in range(20000):
        step()
    rates = []
    for _ in range(a.repeats):
        n, t = 20000, time.perf_counter()
        for _ in range(n):
            step()
        rates.append(n / (time.perf_counter() - t))
    print(json.dumps({"env": name, "steps_per_s_median": statistics.median(rates), "steps_per_s_best": max(rates)}))
