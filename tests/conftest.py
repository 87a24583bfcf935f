"""Shared fixtures: the reference material beside the clone, when it is there."""
from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"
REFERENCE = SHARED / "reference"


@pytest.fixture
def authors_owl() -> Path:
    """The authors' published ontology; tests that need it skip in a user's own clone."""
    path = REFERENCE / "authors_object_onto.owl"
    if not path.exists():
        pytest.skip(f"{path} not present (../shared/reference is only beside rsk's own checkout)")
    return path
