"""Shared set-up of the hil.twin tests: a seeded twin on flat ground sending to chosen loopback ports."""

from __future__ import annotations

from gprsar.geodesy import DEFAULT_HOME
from gprsar.scene import Terrain
from hil.twin.build import build_twin
from hil.twin.core_factory import TwinSetup
from hil.twin.vehicle import TwinVehicle
from sim.sense.imu import ImuConfig
from sim.sense.rangefinder import RangefinderConfig
from sim.sense.rtk import RtkConfig
from sim.wind.wind_field import WindConfig

HOME = DEFAULT_HOME


def twin_setup(*, seed: int = 3, wind_speed: float = 1.0) -> TwinSetup:
    """Flat ground, a light wind of wind_speed [m/s], default sensors, seeded."""
    return TwinSetup(Terrain(), WindConfig(mean_speed=wind_speed), RtkConfig(), RangefinderConfig(), ImuConfig(),
                     seed=seed)


def make_twin(api_port: int, *, speedup: float = 4.0, seed: int = 3, wind_speed: float = 1.0,
              signing_key: bytes | None = None, bind_port: int = 0) -> TwinVehicle:
    """A twin (not started) on flat ground in a light wind, on 127.0.0.1:bind_port (0: any), streaming to
    127.0.0.1:api_port only."""
    return build_twin(twin_setup(seed=seed, wind_speed=wind_speed), HOME, speedup=speedup, api_port=api_port,
                      gcs_port=None, signing_key=signing_key, bind_port=bind_port)
