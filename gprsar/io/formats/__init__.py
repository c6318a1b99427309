"""Readers of GPR recordings made by other systems (GSSI, Sensors & Software, MALÅ, SEG-Y, gprMax) and positions.

Each reader returns a `GprLine` (SI units, see `common`); `gprsar.io.formats.convert` writes it as a gprsar dataset.
"""

from gprsar.io.formats.common import FormatError, GprLine

__all__ = ["FormatError", "GprLine"]
