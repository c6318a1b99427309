"""Cross-check CLI: synthesise traces of a scene for given TX/RX pairs (local ENU) into an .npz.

    python -m gprsar.forward --scene SCENE.toml --antennas PAIRS.csv --out traces.npz [--seed 0]

PAIRS.csv has the header `tx_x,tx_y,tx_z,rx_x,rx_y,rx_z` (metres, local ENU) and one row per trace. The
antennas look straight down (identity attitude). The npz holds `t` [s] (relative to the trigger) and
`traces` [N, Ns] (the impulse responses), plus `tx` and `rx` [N, 3]. A bad CSV or scene exits with status 2.
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import numpy as np

from gprsar.config.scene_schema import load_scene_file
from gprsar.config.validator import ConfigError
from gprsar.forward.synthesize import synthesize

HEADER = ["tx_x", "tx_y", "tx_z", "rx_x", "rx_y", "rx_z"]


class PairsError(ValueError):
    """The antenna-pairs CSV is malformed."""


def read_pairs(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """(tx [N, 3], rx [N, 3]) in metres from a PAIRS.csv file; PairsError naming the problem."""
    try:
        with open(path, newline="") as fh:
            rows = list(csv.reader(fh))
    except OSError as e:
        raise PairsError(f"{path}: cannot read: {e}") from None
    rows = [r for r in rows if any(c.strip() for c in r)]
    if not rows:
        raise PairsError(f"{path}: empty file; expected header {','.join(HEADER)}")
    head = [c.strip() for c in rows[0]]
    if head != HEADER:
        raise PairsError(f"{path}: header must be {','.join(HEADER)}, got {','.join(head)}")
    if len(rows) < 2:
        raise PairsError(f"{path}: no antenna pairs after the header")
    vals = np.empty((len(rows) - 1, 6))
    for i, r in enumerate(rows[1:], start=2):
        if len(r) != 6:
            raise PairsError(f"{path}: line {i}: expected 6 values, got {len(r)}")
        try:
            vals[i - 2] = [float(c) for c in r]
        except ValueError:
            raise PairsError(f"{path}: line {i}: non-numeric value in {r}") from None
    if not np.all(np.isfinite(vals)):
        raise PairsError(f"{path}: non-finite coordinates")
    return vals[:, :3].copy(), vals[:, 3:].copy()


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; returns the exit status (0 ok, 2 bad input)."""
    ap = argparse.ArgumentParser(prog="python -m gprsar.forward", description=__doc__.split("\n\n")[0])
    ap.add_argument("--scene", required=True, help="scene TOML (scene sections and [radar])")
    ap.add_argument("--antennas", required=True, help="CSV with header " + ",".join(HEADER))
    ap.add_argument("--out", required=True, help="output .npz with t and traces")
    ap.add_argument("--seed", type=int, default=0, help="seed for roughness, clutter and noise")
    args = ap.parse_args(argv)
    try:
        tx, rx = read_pairs(args.antennas)
    except PairsError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    try:
        scene, radar = load_scene_file(args.scene)
    except (ConfigError, OSError) as e:  # an invalid file, or one that cannot be read
        print(f"error: scene {args.scene}: {e}", file=sys.stderr)
        return 2
    try:
        res = synthesize(scene, radar, None, tx, rx, None, seed=args.seed)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    np.savez(args.out, t=res.t, traces=res.samples, tx=tx, rx=rx)
    return 0


if __name__ == "__main__":
    sys.exit(main())
