"""Hardware path: wire protocol, transports, state estimate, safety layer, the fixed-rate
adapter loop and a simulated robot endpoint (docs/hardware.md).

Modules: :mod:`~cmd_env.hardware.protocol` (packets), :mod:`~cmd_env.hardware.transport`
(UDP, serial), :mod:`~cmd_env.hardware.estimator`, :mod:`~cmd_env.hardware.safety`,
:mod:`~cmd_env.hardware.runtime` (bundle runtimes, torch-free), :mod:`~cmd_env.hardware.adapter`
(the loop), :mod:`~cmd_env.hardware.simrobot` (the simulated robot), :mod:`~cmd_env.hardware.cli`
(``cmd-bench hw``). Nothing here imports torch or stable-baselines3.
"""
