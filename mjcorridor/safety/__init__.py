"""Runtime assurance for any policy: a decentralised, vectorised safety filter in CBF form
and in RTA form (docs/safety.md), and ``SafePolicy``, which flies any ``act()`` policy
through it."""

from .filter import SafePolicy, SafetyFilter, SafetyResult, barrier_rows, safe_set, solve

__all__ = ["SafePolicy", "SafetyFilter", "SafetyResult", "barrier_rows", "safe_set",
           "solve"]
