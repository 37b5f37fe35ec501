"""towcable_env: the towed cable-body model and the ``CableRendezvous-v0`` and ``CableDelivery-v0`` Gymnasium environments.

Importing the package registers the environments::

    import gymnasium as gym
    import towcable_env

    env = gym.make("CableRendezvous-v0")
    envs = gym.make_vec("CableRendezvous-v0", num_envs=64, vectorization_mode="vector_entry_point")

``gym.make("towcable_env:CableRendezvous-v0")`` imports it for you.
"""
from gymnasium.envs.registration import register, registry

from .gusts import Gust, GustSampler, GustSchedule
from .model import CableParams, state_derivative, tip_position
from .observation import observation_from_state, state_from_observation

__all__ = [
    "ANY_START_ENV_ID", "CableParams", "DELIVERY_ENV_ID", "EIGHT_LINK_ENV_ID", "ENV_ID", "Gust", "GustSampler",
    "GustSchedule", "observation_from_state", "ROBUST_ENV_ID", "ROBUST_TURBULENCE", "state_derivative",
    "state_from_observation", "tip_position",
]

#: The rendezvous (the paper's task): the default env id wherever a file, a model or a caller names none.
ENV_ID = "CableRendezvous-v0"
#: The soft touchdown (towcable_env.delivery_env).
DELIVERY_ENV_ID = "CableDelivery-v0"
#: The rendezvous from any start: the target's x and the initial speed, upper-link length and link angles drawn
#: per episode (the env's default ranges: ``towcable_env.scenario.TARGET_RANGES``, ``INITIAL_STATE_RANGES``).
ANY_START_ENV_ID = "CableRendezvousAnyStart-v0"
#: Any start, the physics randomized (``PHYSICS_RANGES``) and the air drawn per episode from these levels.
ROBUST_ENV_ID = "CableRendezvousRobust-v0"
ROBUST_TURBULENCE = ("none", "light", "moderate")

# No registered max_episode_steps: the environment ends its episodes itself at its `time_limit` (60 s by
# default, whatever the control period), with the penalty of an end without touchdown (see the env's
# docstring). A caller's `max_episode_steps=N` truncates after N steps, in `gym.make` (TimeLimit) and in
# `gym.make_vec(..., vectorization_mode="vector_entry_point")` (the vector env's own counter) alike.
if ENV_ID not in registry:
    register(
        id=ENV_ID,
        entry_point="towcable_env.env:CableRendezvousEnv",
        vector_entry_point="towcable_env.vector_env:CableRendezvousVectorEnv",
    )
# A ladder of difficulty: CableRendezvous-v0 (random gusts) plus Dryden turbulence (towcable_env.turbulence).
for _id, _level in (("CableRendezvousLightTurbulence-v0", "light"), ("CableRendezvousTurbulent-v0", "moderate"),
                    ("CableRendezvousSevereTurbulence-v0", "severe")):
    if _id not in registry:
        register(
            id=_id,
            entry_point="towcable_env.env:CableRendezvousEnv",
            vector_entry_point="towcable_env.vector_env:CableRendezvousVectorEnv",
            kwargs={"turbulence": _level},
        )
# The task suite of issue 18: the rendezvous (above), from any start, and from any start with a wrong model in
# rough air (agents.tasks holds each task's test seeds and its baselines' figures).
for _id, _kwargs in ((ANY_START_ENV_ID, {"randomize_target": True, "randomize_initial_state": True}),
                     (ROBUST_ENV_ID, {"randomize_target": True, "randomize_initial_state": True,
                                      "randomize_physics": True, "turbulence": ROBUST_TURBULENCE})):
    if _id not in registry:
        register(
            id=_id,
            entry_point="towcable_env.env:CableRendezvousEnv",
            vector_entry_point="towcable_env.vector_env:CableRendezvousVectorEnv",
            kwargs=_kwargs,
        )
#: The high-fidelity rendezvous: CableRendezvous-v0 on an 8-link cable (towcable_env.chain, docs/model.md).
EIGHT_LINK_ENV_ID = "CableRendezvousEightLink-v0"
if EIGHT_LINK_ENV_ID not in registry:
    register(
        id=EIGHT_LINK_ENV_ID,
        entry_point="towcable_env.env:CableRendezvousEnv",
        vector_entry_point="towcable_env.vector_env:CableRendezvousVectorEnv",
        kwargs={"cable_links": 8},
    )
if DELIVERY_ENV_ID not in registry:  # the soft touchdown: the tip at most 5 m/s over the ground
    register(
        id=DELIVERY_ENV_ID,
        entry_point="towcable_env.delivery_env:CableDeliveryEnv",
        vector_entry_point="towcable_env.delivery_env:CableDeliveryVectorEnv",
    )
