"""The MuJoCo engine: the original's robot and track in the MuJoCo rigid-body engine (extra mujoco)."""
