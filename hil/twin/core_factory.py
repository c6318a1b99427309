"""Build the twin's FlightCore: the MuJoCo vehicle standing on the scenario's ground at the local ENU origin.

Unlike the offline runner (which starts in hover over a survey plan) the twin starts on the ground, motors at
hover thrust but pressed down by the guidance's below-ground height reference until it takes off.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from gprsar.radar.array_presets import ArrayGeometry, array_preset
from gprsar.scene import Terrain
from sim.flight.airframe import Airframe, m600_pro
from sim.flight.controller import CascadeController
from sim.flight.estimator import EstimatorConfig
from sim.flight.flight_core import FlightCore
from sim.flight.mjcf import build_model
from sim.sense.imu import Imu, ImuConfig
from sim.sense.rangefinder import LaserRangefinder, RangefinderConfig
from sim.sense.rtk import RtkConfig, RtkReceiver
from sim.wind.wind_field import WindConfig, WindField

if TYPE_CHECKING:
    from scenarios.model import Scenario


@dataclass(frozen=True)
class TwinSetup:
    """What the twin flies in: terrain, component configs, seed, start position [m ENU], yaw [rad ENU], rates."""

    terrain: Terrain
    wind: WindConfig
    rtk: RtkConfig
    rangefinder: RangefinderConfig
    imu: ImuConfig
    seed: int = 0
    start_xy: tuple[float, float] = (0.0, 0.0)
    yaw: float = math.pi / 2  # facing north
    control_rate_hz: float = 100.0
    physics_dt: float = 0.002
    ground_half_extent: float = 40.0  # MuJoCo ground around the start [m]
    array: str = "array-3x4"
    accel_max: float = 0.5  # the guidance's horizontal acceleration limit [m/s^2] (PX4 MPC_ACC_HOR on the wire)


def scenario_twin_setup(s: "Scenario") -> TwinSetup:
    """The TwinSetup of scenario `s`: its terrain, wind, sensors and seed (what `python -m hil.twin` flies in)."""
    from scenarios import component_configs as cc

    return TwinSetup(terrain=s.scene.terrain, wind=cc.wind_config(s), rtk=cc.rtk_config(s),
                     rangefinder=cc.rangefinder_config(s), imu=cc.imu_config(s), seed=s.seed,
                     accel_max=s.flight.accel_max)


def ground_clearance(airframe: Airframe) -> float:
    """Height [m] of the payload reference point above flat ground when the vehicle stands on its gear."""
    gear_below_hub = airframe.payload_offset + airframe.payload_size[2] / 2 + 0.05 + 0.02  # sphere radius 0.02
    return gear_below_hub - airframe.payload_offset


def make_twin_core(setup: TwinSetup, airframe: Airframe | None = None) -> FlightCore:
    """A FlightCore standing on the ground at setup.start_xy, sensors seeded from setup.seed."""
    af = airframe or m600_pro()
    geometry: ArrayGeometry = array_preset(setup.array)
    x0, y0 = setup.start_xy
    h0 = ground_clearance(af)
    z_ground = float(setup.terrain.height(x0, y0))
    hub0 = (x0, y0, z_ground + h0 + af.payload_offset + 0.002)
    e = setup.ground_half_extent
    fm = build_model(af, geometry, setup.terrain, ground_extent=(x0 - e, x0 + e, y0 - e, y0 + e),
                     timestep=setup.physics_dt, hub_pos_enu=hub0, yaw=setup.yaw, hfield_resolution=0.1)
    substeps = int(round(1.0 / (setup.control_rate_hz * setup.physics_dt)))
    dt = 1.0 / setup.control_rate_hz
    rf_every = max(1, int(round(setup.control_rate_hz / setup.rangefinder.rate_hz)))
    ss = np.random.SeedSequence(int(setup.seed)).spawn(3)
    ref_off = np.array([0.0, 0.0, -af.payload_offset])
    rtk_off = ref_off + np.asarray(af.rtk_antenna_body, dtype=np.float64)
    rf_off = ref_off + np.asarray(af.rangefinder_body, dtype=np.float64)
    return FlightCore(fm, af, CascadeController(af), EstimatorConfig(), terrain=setup.terrain,
                      wind=WindField(setup.wind, setup.seed),
                      rtk=RtkReceiver(setup.rtk, np.random.default_rng(ss[0])),
                      rangefinder=LaserRangefinder(setup.rangefinder, np.random.default_rng(ss[1])),
                      imu=Imu(setup.imu, np.random.default_rng(ss[2])), dt=dt, substeps=substeps,
                      rf_every=rf_every, ref_off_body=ref_off, rtk_off_body=rtk_off, rf_off_body=rf_off,
                      height_agl=h0, seed=setup.seed, align_time=5.0)
