"""Assemble a twin vehicle (core + guidance + autopilot + driver + MAVLink endpoint) from a TwinSetup."""

from __future__ import annotations

from gprsar.geodesy import GeoPoint
from hil.twin.core_factory import TwinSetup, ground_clearance, make_twin_core
from hil.twin.realtime_driver import RealtimeDriver
from hil.twin.vehicle import TwinVehicle
from sim.flight.autopilot import Autopilot
from sim.flight.guidance import Guidance, GuidanceConfig
from sim.plan.battery import BatterySpec


def build_autopilot(setup: TwinSetup, guidance: GuidanceConfig | None = None) -> Autopilot:
    """The twin's autopilot on a fresh core standing at setup.start_xy: what the MAVLink vehicle flies, and
    what sim.flight.mission_flight replays a command log on."""
    core = make_twin_core(setup)
    cfg = guidance or GuidanceConfig()
    cfg.ground_agl = ground_clearance(core.airframe)
    return Autopilot(core, Guidance(setup.start_xy[0], setup.start_xy[1], setup.yaw, cfg))


def build_twin(setup: TwinSetup, home: GeoPoint, *, speedup: float = 1.0, api_port: int = 14540,
               gcs_port: int | None = 14550, bind_port: int = 0, guidance: GuidanceConfig | None = None,
               battery_wh: float = 600.0, signing_key: bytes | None = None) -> TwinVehicle:
    """A TwinVehicle on 127.0.0.1:bind_port sending to 127.0.0.1:api_port (and gcs_port); not yet running."""
    autopilot = build_autopilot(setup, guidance)
    af = autopilot.core.airframe
    # the survey planner's battery model (momentum-theory hover power at the airframe's mass, avionics included)
    battery = BatterySpec(capacity_wh=battery_wh, mass_kg=af.mass, n_rotors=af.n_rotors)
    driver = RealtimeDriver(autopilot, speedup=speedup)
    targets = [("127.0.0.1", int(api_port))] + ([("127.0.0.1", int(gcs_port))] if gcs_port else [])
    return TwinVehicle(driver, home, targets=tuple(targets), bind=("127.0.0.1", int(bind_port)),
                       battery_wh=battery.capacity_wh, hover_power_w=battery.power_w(), signing_key=signing_key)
