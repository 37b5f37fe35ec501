"""Reinforcement-learning agents (stable-baselines3) and their comparison with the baselines."""
