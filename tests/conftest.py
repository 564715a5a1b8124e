"""Shared test fixtures: the optional shared data folder and an OpenCL context."""
from pathlib import Path

import pytest

SHARED = Path(__file__).resolve().parents[1].parent / "shared"
DATA = SHARED / "data"


@pytest.fixture(scope="session")
def shared_data():
    """``../shared/data`` beside the checkout; tests using it skip when absent."""
    if not DATA.is_dir():
        pytest.skip(f"shared data folder {DATA} is absent (only present in the development workspace)")
    return DATA


@pytest.fixture(scope="session")
def ctx():
    from pvgcl.device import get_context
    return get_context(None)
