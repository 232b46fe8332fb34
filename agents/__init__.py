"""Controllers for the flagenv tasks: trained agents (stable-baselines3 PPO
and SAC, ``agents.train``), hand-written baselines (``agents.baselines``), the
dynamic-programming oracle (``agents.oracle``), evaluation on shared seeds at
any fidelity (``agents.evaluate``) and figures (``agents.plots``).

Importing ``agents`` (or ``agents.cli``) imports neither torch nor
stable-baselines3; the modules that need them import them inside functions.
"""
