"""Comma-separated choices of a command-line option (`--splits`, `--methods`)."""

from __future__ import annotations

from collections.abc import Sequence


def parse_choices(text: str, choices: Sequence[str], option: str) -> list[str]:
    """'a, b' -> ['a', 'b'] (the names as given, in `choices` order); ValueError naming `option` and the choices for
    an unknown name or an empty list, before any work."""
    asked = [c.strip() for c in str(text).split(",") if c.strip()]
    unknown = sorted(set(asked) - set(choices))
    if unknown or not asked:
        raise ValueError(f"{option} {text!r}: choose one or more of {', '.join(choices)}"
                         + (f" (unknown: {', '.join(unknown)})" if unknown else ""))
    return [c for c in choices if c in asked]
