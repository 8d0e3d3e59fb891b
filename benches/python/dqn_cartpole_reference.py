"""CleanRL-style DQN on CartPole-v1 with algorithms.md §21's settings, one thread: the PyTorch
reference for delayrl's DQN preset. Prints the evaluation (10 greedy episodes), the mean Q and
the mean loss of the updates every 10k steps, then the final evaluation.

    python benches/python/dqn_cartpole_reference.py SEED [STEPS]     # needs torch, gymnasium

Settings (§21): Adam lr 5e-4, replay 100k, batch 128, an update every 4 steps, hard target
copy every 500 steps, epsilon 1 -> 0.05 over the first 10k steps, learning starts at 1k,
MLP 120-84 ReLU, Huber loss, gradient-norm clip 10, gamma 0.99, time-limit truncation
bootstrapped (only termination ends the return).

Measured (2026-12-14): final >= 450 on 22 of seeds 1-30 at 100k steps; delayrl with the same
settings (`lr_final_fraction = 1`, `total_steps = 100000`) also on 22 of 30.
"""
import random
import sys

import gymnasium as gym
import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

torch.set_num_threads(1)
SEED = int(sys.argv[1])
TOTAL_STEPS = int(sys.argv[2]) if len(sys.argv) > 2 else 100_000
BUFFER, BATCH, GAMMA = 100_000, 128, 0.99
LEARNING_STARTS, TRAIN_EVERY, TARGET_EVERY = 1_000, 4, 500
EPS_END, EPS_STEPS = 0.05, 10_000

random.seed(SEED)
np.random.seed(SEED)
torch.manual_seed(SEED)


def mlp():
    return nn.Sequential(nn.Linear(4, 120), nn.ReLU(), nn.Linear(120, 84), nn.ReLU(), nn.Linear(84, 2))


q_net, target_net = mlp(), mlp()
target_net.load_state_dict(q_net.state_dict())
optimizer = torch.optim.Adam(q_net.parameters(), lr=5e-4)

obs_buf = np.zeros((BUFFER, 4), np.float32)
next_obs_buf = np.zeros((BUFFER, 4), np.float32)
action_buf = np.zeros(BUFFER, np.int64)
reward_buf = np.zeros(BUFFER, np.float32)
terminated_buf = np.zeros(BUFFER, np.float32)
size = pos = 0


def greedy(obs):
    with torch.no_grad():
        return int(q_net(torch.tensor(obs, dtype=torch.float32)).argmax())


def evaluate(episodes=10):
    env = gym.make("CartPole-v1")
    returns = []
    for i in range(episodes):
        obs, _ = env.reset(seed=10_000 + SEED * 100 + i)
        total = 0.0
        while True:
            obs, reward, terminated, truncated, _ = env.step(greedy(obs))
            total += reward
            if terminated or truncated:
                break
        returns.append(total)
    return float(np.mean(returns))


env = gym.make("CartPole-v1")
env.action_space.seed(SEED)
obs, _ = env.reset(seed=SEED)
loss_sum = q_sum = 0.0
updates = 0
for step in range(1, TOTAL_STEPS + 1):
    epsilon = max(EPS_END, 1.0 - (1.0 - EPS_END) * step / EPS_STEPS)
    action = env.action_space.sample() if random.random() < epsilon else greedy(obs)
    next_obs, reward, terminated, truncated, _ = env.step(action)
    obs_buf[pos], next_obs_buf[pos], action_buf[pos] = obs, next_obs, action
    reward_buf[pos], terminated_buf[pos] = reward, float(terminated)
    pos, size = (pos + 1) % BUFFER, min(size + 1, BUFFER)
    obs = next_obs
    if terminated or truncated:
        obs, _ = env.reset()
    if step > LEARNING_STARTS:
        if step % TRAIN_EVERY == 0:
            idx = np.random.randint(0, size, BATCH)
            with torch.no_grad():
                next_max = target_net(torch.from_numpy(next_obs_buf[idx])).max(1).values
                not_done = 1 - torch.from_numpy(terminated_buf[idx])
                target = torch.from_numpy(reward_buf[idx]) + GAMMA * next_max * not_done
            q_taken = q_net(torch.from_numpy(obs_buf[idx]))
            q_taken = q_taken.gather(1, torch.from_numpy(action_buf[idx]).unsqueeze(1)).squeeze(1)
            loss = F.smooth_l1_loss(q_taken, target)
            loss_sum += float(loss)
            q_sum += float(q_taken.mean())
            updates += 1
            optimizer.zero_grad()
            loss.backward()
            nn.utils.clip_grad_norm_(q_net.parameters(), 10.0)
            optimizer.step()
        if step % TARGET_EVERY == 0:
            target_net.load_state_dict(q_net.state_dict())
    if step % 10_000 == 0:
        n = max(updates, 1)
        print(step, evaluate(), "mean q", q_sum / n, "mean loss", loss_sum / n, flush=True)
        loss_sum = q_sum = 0.0
        updates = 0
print("final", evaluate())
