"""Evaluation harness: suites, metrics, runner, aggregation, leaderboard.

One code path scores every entry -- baselines, trained agents, residual policies, exported
bundles, robot logs -- on the same frozen scenarios (``configs/suites/*.yaml``), from the env's
own observation, against the env's constraint spec (docs/evaluation.md).

    from cmd_env.evaluation import baseline, evaluate, load_suite
    result = evaluate(baseline("backstepping"), load_suite("standard"), "BodyVelocity", "analytic")
"""

from cmd_env.evaluation.entries import baseline_policy
from cmd_env.evaluation.runner import Entry, baseline, evaluate
from cmd_env.evaluation.suites import load as load_suite

__all__ = ["Entry", "baseline", "baseline_policy", "evaluate", "load_suite"]
