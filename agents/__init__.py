"""RL agents: SB3 training, residual policies, sweeps and export.

Keep this ``__init__`` free of heavy imports (torch, stable-baselines3): import them in the
submodules that need them.
"""
