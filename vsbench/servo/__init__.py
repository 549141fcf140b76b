"""Closed-loop servoing: the PBVS runner, episode metrics, traces and plots."""
