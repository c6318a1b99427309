"""`gprtwin convert INPUT OUT.h5 [--positions FILE] [--crs EPSG]`: other systems' GPR files -> gprsar dataset."""

from __future__ import annotations

import argparse
import logging
import sys

from gprsar.io.dataset import DatasetFormatError
from gprsar.io.formats.common import FormatError
from scenarios.cli import EXIT_OK, EXIT_USER_ERROR, Subcommand, register

logger = logging.getLogger(__name__)


def _arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("input", metavar="INPUT", help="a .DZT, .DT1 (+ .HD), .rd3/.rd7 (+ .rad), .sgy/.segy, "
                        "gprMax .out file, or a directory of gprMax .out files")
    parser.add_argument("output", metavar="OUT.h5", help="the gprsar dataset to write")
    parser.add_argument("--positions", metavar="FILE",
                        help="antenna positions: .csv/.xyz table, MAVLink .tlog, ArduPilot .bin or PX4 .ulg")
    parser.add_argument("--crs", metavar="EPSG", help="CRS of projected positions (e.g. 32613 or EPSG:32613)")
    parser.add_argument("--gnss-lag", type=float, default=None, metavar="S",
                        help="GNSS lag [s] (default: estimated from the log or its GPS delay parameter)")


def _run(args: argparse.Namespace) -> int:
    from gprsar.io.formats.convert import convert

    try:
        rec = convert(args.input, args.output, args.positions, args.crs, args.gnss_lag)
    except (FormatError, DatasetFormatError) as exc:
        print(f"gprtwin convert: error: {exc}", file=sys.stderr)
        return EXIT_USER_ERROR
    print(f"{args.output}: {rec.n_scans} traces x {rec.samples.shape[1]} samples, dt {rec.dt * 1e12:.4g} ps, "
          f"from {rec.attrs.get('source_format')}")
    return EXIT_OK


register(Subcommand(
    "convert", "convert a GSSI / pulseEKKO / MALA / SEG-Y / gprMax recording into a gprsar dataset",
    _arguments, _run,
    "Read a GPR recording made by another system (and optionally its positions from a table or an autopilot "
    "log, time-aligned to the traces) and write the project's HDF5 dataset. See gprsar/DATASET.md."))
