"""agents: the SB3 VecEnv adapter, residual wrapper, training from the YAML files, loading models.

``agents.load_agent(path)`` (:func:`agents.loading.load_agent`) loads a saved PPO/SAC model,
plain or residual, as a policy acting on raw observations.
"""

__all__ = ["load_agent"]


def __getattr__(name):
    # lazy, so that ``import agents`` stays light and ``python -m agents.loading`` runs cleanly
    if name == "load_agent":
        from agents.loading import load_agent

        return load_agent
    raise AttributeError(f"module 'agents' has no attribute {name!r}")
