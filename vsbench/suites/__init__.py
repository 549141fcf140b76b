"""Suites: specs, profiles, the runner, its cache and executors."""
