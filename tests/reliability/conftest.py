"""The reliability suite (issue 11): hypothesis profiles. Its helpers (checks.py,
stages.py) import by name: pytest puts this folder on ``sys.path`` (rootdir-less
``prepend`` import mode) and ``tests/`` through the ``pythonpath`` option."""

from __future__ import annotations

# hypothesis profiles: small by default (the suite stays well under 3 minutes in
# `make test`), SKIN_WRINKLES_FUZZ_PROFILE=long for the large on-demand run
import os

from hypothesis import HealthCheck, settings

settings.register_profile("default", max_examples=int(os.environ.get(
    "SKIN_WRINKLES_FUZZ_EXAMPLES", "25")), deadline=None, derandomize=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
settings.register_profile("long", max_examples=int(os.environ.get(
    "SKIN_WRINKLES_FUZZ_EXAMPLES", "1000")), deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
settings.load_profile(os.environ.get("SKIN_WRINKLES_FUZZ_PROFILE", "default"))
