"""Drivers: learned (Q-table, DQN) and hand-written (the original's ladder controller)."""
