"""Evaluating agents: agents, fixed episode sets, `evaluate` and its tables (`evaluate`);
TensorBoard callbacks (`callbacks`); videos of episodes (`videos`).
"""
