"""Evaluation harness: suites, metrics, runner, aggregation, leaderboard."""
