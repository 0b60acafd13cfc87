"""``multilinear``: the paper's fuzzy V-function, the triangular-membership interpolant as is."""

from __future__ import annotations

import dataclasses

from ..vfunction import VFunction
from .base import Representation


@dataclasses.dataclass(frozen=True)
class Multilinear(Representation):
    """The V-iteration result itself (:class:`~pdtorch.vfunction.VFunction`), unchanged."""

    name = "multilinear"
    value_type = VFunction

    def build(self, base: VFunction, *, progress: bool = False) -> VFunction:
        return base
