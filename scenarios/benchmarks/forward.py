"""Benchmark: `gprsar.forward.synthesize.synthesize` on the landmine survey (seed 001 Sec. VI), 3x4 array.

Positions are generated here (the integrated run uses the flight twin's): U-20 straight sweeps along y, 0.2 m
apart, at 1.5 m, 2.33 cm along-track per 2-channel acquisition step, the array's 6-step switching sequence
(12 channels), alternate sweeps flown backwards (yaw flipped). Scene, radar, array, seed and area are the
landmines scenario's (scenarios/landmines.toml: 15 targets, stones, 1 cm rms rough surface over the 4.5 m x
12 m area), passed to synthesize as the scenario runner passes them. Timing excludes one small warm-up call
(numba compilation / cache load). peak_mb is the process's peak resident set size (ru_maxrss).
"""

from __future__ import annotations

import math
import os
import time

import numpy as np

from gprsar.forward.synthesize import synthesize
from gprsar.radar.array_presets import ArrayGeometry, array_preset
from gprsar.stage_timing import StageTiming, peak_rss_mb


def sweep_positions(geometry: ArrayGeometry, x_sweeps: np.ndarray, y_min: float, y_max: float, height: float,
                    step: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(tx [N,3], rx [N,3], channel [N], q_body_to_enu [N,4]) for straight sweeps along y [m]."""
    tx_l, rx_l, ch_l, q_l = [], [], [], []
    n_steps = int(math.floor((y_max - y_min) / step)) + 1
    for k, xs in enumerate(x_sweeps):
        fwd = k % 2 == 0
        yaw = math.pi / 2 if fwd else -math.pi / 2
        R = np.array([[math.cos(yaw), -math.sin(yaw), 0.0], [math.sin(yaw), math.cos(yaw), 0.0], [0, 0, 1.0]])
        q = np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])
        ys = y_min + step * np.arange(n_steps)
        if not fwd:
            ys = ys[::-1]
        for i, y in enumerate(ys):
            c = np.array([xs, y, height])
            for row in geometry.steps[i % len(geometry.steps)]:
                t_id, r_id = geometry.channels[row]
                tx_l.append(c + R @ geometry.tx_offset_body[t_id])
                rx_l.append(c + R @ geometry.rx_offset_body[r_id])
                ch_l.append(row)
                q_l.append(q)
    return np.array(tx_l), np.array(rx_l), np.array(ch_l, np.int16), np.array(q_l)


def bench_forward_landmines_array() -> dict:
    """Time the landmine survey synthesis (~50,000 A-scans x 512 samples) [s]; returns the bench record."""
    from scenarios.overrides import find_scenario
    from scenarios.schema import load_scenario

    s = load_scenario(find_scenario("landmines"))
    scene, radar = s.scene, s.radar
    geom = array_preset(radar.array)
    x_sweeps = np.arange(-1.2, 5.6 + 1e-9, 0.2)
    tx, rx, ch, q = sweep_positions(geom, x_sweeps, -2.0, 14.5, 1.5, 0.0233)
    area = s.area.bounds
    synthesize(scene, radar, geom, tx[:64], rx[:64], ch[:64], q[:64], seed=s.seed, area=area)  # warm-up
    timing = StageTiming()
    c0 = time.process_time()
    with timing.stage("synthesize"):
        res = synthesize(scene, radar, geom, tx, rx, ch, q, seed=s.seed, area=area)
    sec = timing.seconds["synthesize"]
    cpu = time.process_time() - c0
    peak_mb = peak_rss_mb()
    info = res.info
    return {
        "name": "forward_landmines_array",
        "seconds": sec,
        "peak_mb": peak_mb,
        "params": {"n_scans": int(tx.shape[0]), "n_samples": radar.n_samples, "n_targets": len(scene.targets),
                   "n_items": info["n_items"], "n_clutter": info["n_points"],
                   "n_surface_cells": info["n_surface_cells"], "array": geom.name, "seed": s.seed,
                   "area": list(area), "cpus": os.cpu_count()},
        "note": (f"synthesize; cpu {cpu:.1f} s, load {os.getloadavg()[0]:.1f}; kernels {info['kernel_s']:.1f} s "
                 f"(surface {info['surface_kernel_s']:.1f} s); U-20 sweeps {x_sweeps.size} x {geom.name}; "
                 "warm-up excluded"),
    }


if __name__ == "__main__":
    import json

    print(json.dumps(bench_forward_landmines_array()))
