"""Shared fixtures: the default IGRF-14 grid, built once per machine into the user cache."""

from __future__ import annotations

import pytest

from geomagnav.field import FieldGrid


@pytest.fixture(scope="session")
def grid() -> FieldGrid:
    return FieldGrid.load()
