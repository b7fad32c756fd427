"""The PrusaSlicer G-code parser: filament extruded by feature type (METHOD section 9).

Pure text processing, kept apart from :mod:`.slicer` (which runs the slicer)
so that it can be read and tested on its own; the slice store's key includes
this parser's source (:func:`.slicer._parser_identity`), so a change here
invalidates every stored slice.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Iterable, Sequence

__all__ = ["SUPPORT_TYPES", "FilamentUse", "parse_gcode_filament"]

#: The feature types counted as support.
SUPPORT_TYPES = ("Support material", "Support material interface")


@dataclass(frozen=True)
class FilamentUse:
    """Filament deposited by a G-code program, in mm of filament.

    Attributes
    ----------
    by_type : filament per ``;TYPE:`` feature ("" before the first one)
    support : under the support material types
    total : all of it
    """

    by_type: dict[str, float]
    support: float
    total: float

    @property
    def support_share(self) -> float:
        return self.support / self.total if self.total > 0 else float("nan")


_WORD = re.compile(r"([A-Za-z])\s*([-+]?(?:\d+\.?\d*|\.\d+))")


def parse_gcode_filament(gcode: str | Iterable[str], support_types: Sequence[str] = SUPPORT_TYPES) -> FilamentUse:
    """Sum the filament deposited per feature type of a G-code program.

    Understands absolute (``M82``, the default) and relative (``M83``)
    extrusion, ``G92 E`` resets, and retractions: a negative E move pulls
    filament back, and the following positive moves first re-prime that
    amount (it was never deposited, so it is not counted) before anything is
    counted as extruded. Only positive increments beyond that count, under the
    ``;TYPE:`` comment that is current when they are made. ``G10``/``G11``
    firmware retraction moves no E and needs no special case.

    Parameters
    ----------
    gcode : the program text, or an iterable of its lines
    support_types : feature names whose filament counts as support

    Returns
    -------
    FilamentUse
    """
    lines = gcode.splitlines() if isinstance(gcode, str) else gcode
    relative = False
    position = 0.0
    retracted = 0.0
    current = ""
    by_type: dict[str, float] = {}
    for raw in lines:
        line = raw.strip()
        if line.startswith(";TYPE:"):
            current = line[len(";TYPE:") :].strip()
            continue
        code = line.split(";", 1)[0].strip()
        if not code:
            continue
        command = code.split(None, 1)[0].upper()
        if command == "M82":
            relative = False
        elif command == "M83":
            relative = True
        elif command == "G92":
            words = dict((k.upper(), float(v)) for k, v in _WORD.findall(code[len(command) :]))
            if "E" in words:
                position = words["E"]
            elif len(code.split()) == 1:  # bare G92 resets every axis
                position = 0.0
        elif command in ("G0", "G1", "G2", "G3"):
            words = dict((k.upper(), float(v)) for k, v in _WORD.findall(code[len(command) :]))
            if "E" not in words:
                continue
            delta = words["E"] if relative else words["E"] - position
            position = position + delta if relative else words["E"]
            if delta < 0:
                retracted -= delta
            elif delta > 0:
                primed = min(delta, retracted)
                retracted -= primed
                deposited = delta - primed
                if deposited > 0:
                    by_type[current] = by_type.get(current, 0.0) + deposited
    support = float(sum(by_type.get(t, 0.0) for t in support_types))
    return FilamentUse(by_type, support, float(sum(by_type.values())))
