"""Command-line helpers shared by ``ip3d rig`` and ``ip3d bridge``."""
from __future__ import annotations

__all__ = ["parse_settings"]


def parse_settings(items: list[str]) -> dict[str, float]:
    """``["NAME=VALUE", ...]`` (``--set`` options) as a dict; ValueError names a bad item."""
    settings = {}
    for item in items:
        name, _, value = item.partition("=")
        try:
            settings[name] = float(value)
        except ValueError:
            raise ValueError(f"--set {item!r}: expected NAME=NUMBER") from None
        if not name:
            raise ValueError(f"--set {item!r}: expected NAME=NUMBER")
    return settings
