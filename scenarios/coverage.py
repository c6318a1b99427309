"""`gprtwin coverage` / `make coverage`: samples-per-cell statistics of a planned scheme or of a flown dataset.

The statistics are `sim.coverage`'s (seed 001 eq. 3 cells, Table I); this CLI prints them (one JSON object with
--json) and draws the map with `scenarios.figures.plot_samples_per_cell` (--png).

CLI: python -m scenarios.coverage --scheme U-40 --area 0.8x0.8 --step 0.02 --json
     python -m scenarios.coverage --dataset runs/x/dataset.h5 [--area ...] --json [--png map.png]
"""

from __future__ import annotations

import argparse
import json
import sys

from gprsar.radar.array_presets import array_preset
from scenarios.figures import plot_samples_per_cell
from sim.coverage import (cell_sizes, coverage_stats, dataset_positions, measurement_positions,
                          samples_per_cell_map, theoretical_plan)
from sim.plan.heading import DEFAULT_HEADING, HEADINGS
from sim.plan.sweep_patterns import F_MAX_DEFAULT, parse_area


def main(argv: list[str] | None = None) -> int:
    """CLI entry point: print the coverage statistics of a scheme or of a flown dataset."""
    ap = argparse.ArgumentParser(prog="gprtwin coverage", description=__doc__.split("\n")[0])
    ap.add_argument("--scheme", help="U-dx or 3X-dx (dx in cm), e.g. U-20")
    ap.add_argument("--area", help="'WxL' (from the ENU origin) or 'x_min,x_max,y_min,y_max' [m]")
    ap.add_argument("--array", default="array-3x4", help="array preset (array-3x4, single-1x2)")
    ap.add_argument("--height", type=float, default=1.5, help="height above ground [m]")
    ap.add_argument("--speed", type=float, default=0.5, help="sweep speed [m/s]")
    ap.add_argument("--step", type=float, default=None,
                    help="along-track trigger spacing [m] (default speed x step duration)")
    ap.add_argument("--cell", choices=("criterion", "nyquist"), default="criterion")
    ap.add_argument("--f-max", type=float, default=F_MAX_DEFAULT, help="highest processed frequency [Hz]")
    ap.add_argument("--heading", choices=HEADINGS, default=DEFAULT_HEADING, help="yaw on the sweeps")
    ap.add_argument("--dataset", help="analyse the flown positions of this dataset.h5 instead of a scheme")
    ap.add_argument("--include-off-sweep", action="store_true", help="keep scans flagged OFF_SWEEP (dataset)")
    ap.add_argument("--png", help="write the samples-per-cell map to this PNG")
    ap.add_argument("--json", action="store_true", help="print exactly one JSON object")
    args = ap.parse_args(argv)
    try:
        area = parse_area(args.area) if args.area else None
        along, across = cell_sizes(args.cell, f_max=args.f_max, height=args.height)
        if args.dataset:
            pos, sw, ds_area = dataset_positions(args.dataset, include_off_sweep=args.include_off_sweep)
            area = area or ds_area
            if area is None:
                raise ValueError("the dataset has no 'area' attribute; pass --area")
            stats = coverage_stats(pos, area, along, across, sweep_ids=sw)
            stats["scheme"] = args.scheme or "flown"
            stats["dataset"] = str(args.dataset)
        else:
            if not args.scheme or area is None:
                raise ValueError("give --scheme and --area (or --dataset)")
            geometry = array_preset(args.array)
            plan = theoretical_plan(args.scheme, area, geometry, height=args.height, speed=args.speed,
                                    cell=args.cell, f_max=args.f_max)
            pos, sw, _ = measurement_positions(plan, geometry, step=args.step, heading=args.heading)
            stats = coverage_stats(pos, area, along, across, sweep_ids=sw)
            stats["scheme"] = plan.scheme
            stats["array"] = args.array
            stats["step"] = float(args.step if args.step is not None else plan.speed * geometry.step_duration)
        stats["area"] = list(area)
        if args.png:
            counts = samples_per_cell_map(pos, area, along, across)
            plot_samples_per_cell(counts, area, across, along, args.png, title=f"{stats['scheme']} samples per cell")
            stats["png"] = str(args.png)
    except (ValueError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(stats))
    else:
        print(f"{stats['scheme']}: samples/cell mean {stats['samples_per_cell_mean']:.2f} "
              f"std {stats['samples_per_cell_std']:.2f}, coverage {stats['coverage_pct']:.2f} %, "
              f"sweeps {stats['sweeps']}, grid {stats['grid_shape'][0]} x {stats['grid_shape'][1]} cells of "
              f"{100 * stats['pitch_across']:.2f} cm x {100 * stats['pitch_along']:.2f} cm (across x along)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
