"""``linefollow train --preset NAME``: named sets of train options, each defined here once.

A preset fills in the options the user did not give (explicit options override it); the values
are the option destinations of ``linefollow train`` (``commands/train.py``).
"""

from __future__ import annotations

from linefollow.common.errors import LinefollowError

# name -> (what it is, the options it sets)
PRESETS: dict[str, tuple[str, dict]] = {
    "original": ("today's default, the original's tabular Q-learning at the fixed 15 rad/s",
                 {"algo": "qlearning"}),
    "race": ("the recommended learned racing driver: the cross-entropy method on camera rows, the "
             "wheel speeds its encoders read and the grip it has found, wheel speeds out, with the "
             "--cem-* defaults (every start driven without and with the friction circle, so one "
             "model laps in both physics; trained on race_city and random tracks, never the "
             "held-out random:9000-9019)",
             {"algo": "cem", "actions": "wheels", "reward": "progress", "lost_penalty": 20.0}),
    "race-circle": ("the racing driver trained only where braking and cornering share one grip "
                    "(the friction circle on, every start from rest or rolling, 40 s episodes, 4 "
                    "starts a track, a line loss costing 200 m of progress), 40 generations",
                    {"algo": "cem", "actions": "wheels", "reward": "progress",
                     "lost_penalty": 200.0, "friction_circle": True, "cem_both_physics": False,
                     "cem_circle_horizon_s": 40.0, "cem_starts": 4, "cem_generations": 40}),
    "race-ppo": ("a racing driver learned by gradient: Stable-Baselines3 PPO on the racing "
                 "driver's inputs (camera rows, encoders, grip), normalised wheel speeds out, the "
                 "--ppo-* defaults, on race_city from random points of its line (add "
                 "--friction-circle to learn where braking and cornering share one grip)",
                 {"algo": "ppo", "actions": "wheels-normalised", "reward": "progress",
                  "lost_penalty": 20.0}),
    "race-ppo-circle": ("the gradient racing driver where braking and cornering share one grip: "
                        "race-ppo with the friction circle, 30 M steps (23-25 CPU-minutes), "
                        "a discount of 0.995 (about 14 s), a lost line costing 10 m, rolling "
                        "starts up to 0.65 of the cap, the last 8 camera rows and the learning "
                        "rate decayed to 0 over the last 4.5 M steps",
                        {"algo": "ppo", "actions": "wheels-normalised", "reward": "progress",
                         "lost_penalty": 10.0, "friction_circle": True, "steps": 30_000_000,
                         "ppo_gamma": 0.995, "ppo_rolling": 0.65, "ppo_k": 8,
                         "ppo_anneal_lr": True, "ppo_anneal_from": 0.85}),
    "speed4": ("the original's speed learner Speed_4", {"algo": "q-speed"}),
}


def describe() -> str:
    """The --preset help: every preset with what it sets."""
    parts = []
    for name, (what, opts) in PRESETS.items():
        sets = ", ".join(f"--{k.replace('_', '-')} {v}" for k, v in opts.items())
        parts.append(f"{name}: {what} ({sets})")
    return "; ".join(parts)


def apply(args) -> None:
    """Fill in ``args.preset``'s values where the user gave no option (None)."""
    name = getattr(args, "preset", None)
    if name is None:
        return
    if name not in PRESETS:
        raise LinefollowError(f"--preset {name!r} does not exist; choose {', '.join(PRESETS)}")
    for dest, value in PRESETS[name][1].items():
        if getattr(args, dest, None) is None:
            setattr(args, dest, value)
