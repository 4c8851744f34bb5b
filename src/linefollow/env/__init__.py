"""The Gymnasium environments: ``LineFollowEnv`` (one robot) and ``LineFollowVectorEnv`` (N robots
in one batched simulator), both over one simulator engine."""

from linefollow.env.gym_env import LineFollowEnv, LineFollowVectorEnv

__all__ = ["LineFollowEnv", "LineFollowVectorEnv"]
