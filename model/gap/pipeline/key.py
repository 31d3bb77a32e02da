"""The name of a catalogue entry, an effect at a location: one type for the whole package."""

from __future__ import annotations

from typing import NamedTuple

__all__ = ["Key"]


class Key(NamedTuple):
    """A catalogue effect at a location, ``Key("quadratic_drag", "swing")``.

    A tuple: it equals and hashes as the plain ``(effect, location)`` pair, so a dict keyed
    by either finds the other, and JSON writes it as the same two-element list.
    :attr:`label` is how the reports write it."""

    effect: str
    location: str

    @property
    def label(self) -> str:
        """``effect@location``."""
        return f"{self.effect}@{self.location}"

    @classmethod
    def of(cls, effect) -> Key:
        """The key of an :class:`~model.core.effects.Effect` (its name and location)."""
        return cls(effect.name, effect.location)

    @classmethod
    def parse(cls, label: str) -> Key:
        """The key a label ``effect@location`` writes."""
        effect, location = label.split("@")
        return cls(effect, location)
