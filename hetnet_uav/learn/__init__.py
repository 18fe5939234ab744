"""Learners: Double DQN on stable-baselines3 and Envelope MORL."""
