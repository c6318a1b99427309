"""`gprtwin export RUN_DIR --to geojson|kml|geotiff|vtk|segy`: a run's products in GIS, 3D-viewer and seismic formats."""

from __future__ import annotations

import argparse
import logging

from scenarios.cli import EXIT_OK, EXIT_USER_ERROR, Subcommand, register

logger = logging.getLogger(__name__)


def _arguments(parser: argparse.ArgumentParser) -> None:
    from gprsar.io.export import FORMATS

    parser.add_argument("run_dir", metavar="RUN_DIR", help="a run folder (runs/<name>/ or `gprtwin process --out`)")
    parser.add_argument("--to", dest="formats", action="append", required=True, metavar="FORMAT",
                        help=f"export format, repeatable or comma-separated: {', '.join(FORMATS)}")
    parser.add_argument("--out", default=None, metavar="DIR", help="output folder (default: RUN_DIR)")
    parser.add_argument("--crs", default=None, metavar="CRS",
                        help="projected CRS of GeoTIFF / SEG-Y coordinates: local-tm (the run's default), utm "
                        "(the zone of home) or a name such as EPSG:32630")
    parser.add_argument("--channel", dest="channels", action="append", type=int, default=None, metavar="C",
                        help="SEG-Y: export only this channel (repeatable; default every channel)")


def _run(args: argparse.Namespace) -> int:
    from gprsar.io.export import ExportError, export_run

    formats = [f.strip().lower() for item in args.formats for f in item.split(",") if f.strip()]
    try:
        files = export_run(args.run_dir, formats, args.out, crs=args.crs, channels=args.channels)
    except (ExportError, ValueError) as exc:  # also an unreadable image.h5 / dataset.h5, a bad --crs
        logger.error("gprtwin export: error: %s", exc)
        return EXIT_USER_ERROR
    for p in files:
        print(p)
    return EXIT_OK


register(Subcommand(
    "export", "export a run to GeoJSON / KML (detections), GeoTIFF (depth slices), VTK (volume), SEG-Y (B-scans)",
    _arguments, _run,
    "Write a run's detections as GeoJSON and KML points (WGS-84 lon/lat, score, depth), its depth slices as a "
    "GeoTIFF, its volume as VTK image data (.vti) and its B-scans as SEG-Y with antenna coordinates in the trace "
    "headers, all placed on the Earth through the home point and CRS recorded in image.h5 / dataset.h5."))
