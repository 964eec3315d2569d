"""Shared test settings: the hypothesis profiles (a bounded number of examples in CI)."""

import os

from hypothesis import HealthCheck, settings

# CI (CI=true): few examples, no deadline (the machine is shared); locally a few more.
settings.register_profile("ci", max_examples=50, deadline=None, suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("dev", max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
# FINKEN_HYPOTHESIS_PROFILE=long: a thorough search before a release.
settings.register_profile("long", max_examples=2000, deadline=None, suppress_health_check=[HealthCheck.too_slow])
settings.load_profile(os.environ.get("FINKEN_HYPOTHESIS_PROFILE", "ci" if os.environ.get("CI") == "true" else "dev"))
