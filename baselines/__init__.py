"""Model-based controllers (LQR, backstepping, ...) behind the one Policy protocol.

Policy protocol (SB3's shape): ``predict(obs, state=None, episode_start=None,
deterministic=True) -> (action, state)`` plus ``reset()``. Keep this ``__init__`` free of heavy
imports; import controllers from their submodules.
"""
