"""Assemble a twin vehicle (core + guidance + autopilot + driver + MAVLink endpoint) from a TwinSetup, and its
virtual radar (forward model + radar device on a pseudo-terminal)."""

from __future__ import annotations

import dataclasses
import os
import tty
from dataclasses import dataclass

from gprsar.geodesy import GeoPoint
from hil.radar.device import RadarDevice
from hil.radar.frame_format import DeviceState
from hil.radar.serial_link import SerialLink
from hil.radar.settings import RadarSettings
from hil.twin.core_factory import TwinSetup, ground_clearance, make_twin_core
from hil.twin.realtime_driver import RealtimeDriver
from hil.twin.vehicle import TwinVehicle
from hil.twin.virtual_radar import RadarClock, SynthesisSpec, VirtualRadar
from sim.flight.autopilot import Autopilot
from sim.flight.guidance import Guidance, GuidanceConfig
from sim.plan.battery import BatterySpec


def build_autopilot(setup: TwinSetup, guidance: GuidanceConfig | None = None) -> Autopilot:
    """The twin's autopilot on a fresh core standing at setup.start_xy: what the MAVLink vehicle flies, and
    what sim.flight.mission_flight replays a command log on (guidance limits: `guidance`, else the defaults
    with setup.accel_max)."""
    core = make_twin_core(setup)
    cfg = dataclasses.replace(guidance) if guidance is not None else GuidanceConfig(accel_max=setup.accel_max)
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


@dataclass
class TwinRadar:
    """The twin's virtual radar behind a pseudo-terminal: its device, its frame source and the pty's path."""

    device: RadarDevice
    radar: VirtualRadar
    path: str  # the slave side, opened by the bench as it would open /dev/ttyUSB0
    _fds: tuple[int, int]

    def start(self) -> None:
        """Serve the radar in its thread."""
        self.device.start()

    def close(self) -> None:
        """Stop the device and the synthesis worker, close the pty."""
        self.device.close()
        self.radar.close()
        for fd in self._fds:
            try:
                os.close(fd)
            except OSError:
                pass


def build_radar(vehicle: TwinVehicle, spec: SynthesisSpec, settings: RadarSettings, *, speedup: float,
                clock: RadarClock | None = None, workers: int = 1) -> TwinRadar:
    """The virtual radar of `vehicle` on a new pty: synthesis along its true poses, triggers as CAMERA_TRIGGER."""
    master, slave = os.openpty()
    tty.setraw(slave)
    driver = vehicle.driver
    vr = VirtualRadar(spec, driver.history, clock=clock, on_trigger=vehicle.camera_trigger, workers=workers)
    sp = speedup if speedup > 0 else 50.0  # a free-running twin: pace the radar as if 50x
    # never drop steps to catch up: every frame carries its own trigger time, late is only latency
    device = RadarDevice(SerialLink(master), vr.source, settings, speedup=sp, amplitude_scale=vr.amplitude_scale,
                         clock=vr.device_clock(sp, lambda: driver.state.t), epoch=0.0, max_lag_cycles=1e9)
    vr.streaming = lambda: device.state == DeviceState.STREAMING
    driver.gate = vr.may_step  # the simulation waits for the radar rather than leaving it behind
    return TwinRadar(device, vr, os.ttyname(slave), (slave,))
