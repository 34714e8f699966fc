"""Test configuration: hypothesis profiles.

CI (and any run with ``CI`` set) uses the derandomized ``ci`` profile so a
green run stays green; locally ``HYPOTHESIS_PROFILE=dev`` runs more examples.
"""

import os

from hypothesis import HealthCheck, settings

settings.register_profile(
    "ci",
    derandomize=True,
    max_examples=60,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
    print_blob=True,
)
settings.register_profile("dev", max_examples=400, deadline=None, print_blob=True)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))
