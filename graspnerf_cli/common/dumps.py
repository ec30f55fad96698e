"""Config fields added after datasets or runs were made with the config: left out of dumps at their defaults."""

from __future__ import annotations

from typing import ClassVar

from pydantic import BaseModel, model_serializer


class OmitsAddedDefaults(BaseModel):
    """A model whose ``ADDED_FIELDS`` are left out of its dumps while they hold their defaults, so a
    config made before such a field existed serialises, and fingerprints, exactly as it did."""

    ADDED_FIELDS: ClassVar[tuple[str, ...]] = ()

    @model_serializer(mode="wrap")
    def _omit_added_defaults(self, handler):
        data = handler(self)
        if isinstance(data, dict):
            for name in self.ADDED_FIELDS:
                if name in data and getattr(self, name) == type(self).model_fields[name].default:
                    data.pop(name)
        return data
