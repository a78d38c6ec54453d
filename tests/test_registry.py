"""The plugin registry imports on use and names what is available."""

from __future__ import annotations

import pytest

from dtdata.errors import RecipeError
from dtdata.registry import available, resolve


def test_resolve_known_plugins() -> None:
    assert resolve("tracker", "sort").__name__ == "SortTracker"
    assert "motion" in available("detector")


def test_unknown_plugin_lists_the_available_ones() -> None:
    with pytest.raises(RecipeError, match=r"unknown tracker 'nope'; available: .*sort"):
        resolve("tracker", "nope")
