"""Shared test configuration.

- ``backend`` fixture: every evaluator test body runs once with the numpy reference and once with
  the OpenCL kernels (on the default device: PoCL here).
- ``CLINTERP_TEST_SMALL=1`` (set for the Oclgrind pass) caps the large sizes via :func:`size`.
- ``CLINTERP_SWEEP=1`` runs the ``sweep`` tests (every kernel family at every lane width and
  size, tests/test_layouts.py); .ci/run does, as a step of its own.
- ``CLINTERP_TUNING=0``: a tuning file in the user's cache (``clinterp tune``) does not change
  the layouts the tests run.
- ``CLINTERP_OCLGRIND_LOG=path`` (set by .ci/run under Oclgrind): after every test, anything
  Oclgrind logged (invalid access, data race) fails that test.
- Hypothesis: the ``ci`` profile (derandomised) is active when ``CI`` is set.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, settings

settings.register_profile(
    "ci",
    derandomize=True,
    max_examples=40,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
settings.register_profile(
    "dev",
    max_examples=60,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
settings.register_profile(
    "oclgrind",
    derandomize=True,
    max_examples=3,
    deadline=None,
    suppress_health_check=list(HealthCheck),
)
if os.environ.get("CLINTERP_OCLGRIND_LOG"):
    settings.load_profile("oclgrind")
elif os.environ.get("CI"):
    settings.load_profile("ci")
else:
    settings.load_profile("dev")

SMALL = os.environ.get("CLINTERP_TEST_SMALL", "") == "1"
os.environ.setdefault("CLINTERP_TUNING", "0")


def size(n: int, small: int = 64) -> int:
    """``n`` normally; ``min(n, small)`` in the small (Oclgrind) pass."""
    return min(n, small) if SMALL else n


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """``sweep`` tests (every lane width at every size: minutes) run with ``CLINTERP_SWEEP=1``,
    as .ci/run's separate step does; otherwise they are skipped with that reason."""
    if os.environ.get("CLINTERP_SWEEP") == "1":
        return
    skip = pytest.mark.skip(reason="the full lane-width sweep runs with CLINTERP_SWEEP=1 "
                            "(.ci/run's sweep step)")
    for item in items:
        if "sweep" in item.keywords:
            item.add_marker(skip)


@pytest.fixture(params=["numpy", "opencl"])
def backend(request: pytest.FixtureRequest) -> str:
    """Implementation under test: the numpy reference or the OpenCL kernels."""
    return request.param


@pytest.fixture(params=[np.float64, np.float32], ids=["f64", "f32"])
def dtype(request: pytest.FixtureRequest) -> type:
    """Floating dtype of the inputs (results follow it)."""
    return request.param


@pytest.fixture(autouse=True)
def _oclgrind_clean() -> object:
    """Fail a test if Oclgrind reported anything while it ran."""
    log = os.environ.get("CLINTERP_OCLGRIND_LOG")
    if not log:
        yield
        return
    path = Path(log)
    before = path.stat().st_size if path.exists() else 0
    yield
    if path.exists() and path.stat().st_size > before:
        with path.open() as fh:
            fh.seek(before)
            text = fh.read()
        if text.strip():
            pytest.fail(f"Oclgrind reported errors:\n{text[:4000]}")
