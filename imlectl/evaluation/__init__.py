"""Rollouts, metrics and latency measurement; results are `evaluation` artifacts."""
