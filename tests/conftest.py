"""Shared fixtures. Real logs live in ../shared/data (beside the project); tests using them skip where
that folder is absent, as in a user's fresh clone."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

# Rich/Typer output must not depend on the terminal the tests run in.
os.environ.setdefault("TERMINAL_WIDTH", "200")
os.environ["_TYPER_FORCE_DISABLE_TERMINAL"] = "1"
os.environ.pop("FORCE_COLOR", None)
os.environ.pop("GITHUB_ACTIONS", None)

SHARED_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    if not SHARED_DATA.is_dir():
        pytest.skip("../shared/data is absent (real logs are not part of the project)")
    return SHARED_DATA
