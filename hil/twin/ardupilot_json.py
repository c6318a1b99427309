"""CLI: `python -m hil.twin.ardupilot_json [--port 9002] [--scenario landmines]` -- the MuJoCo twin as
ArduPilot SITL's JSON physics backend (start it, then `sim_vehicle.py -v ArduCopter -f JSON:127.0.0.1 ...`;
see hil/twin/README_ardupilot_json.md)."""

from __future__ import annotations

import argparse
import logging
import signal
import sys
from typing import Callable

import numpy as np

from hil.twin.ardupilot_json_physics import ArduPilotJsonPhysics, PhysicsConfig
from hil.twin.ardupilot_json_server import ArduPilotJsonServer
from hil.twin.ardupilot_motors import FRAMES, ap_frame, ardupilot_airframe
from sim.flight.airframe import m600_pro
from sim.sense.rangefinder import LaserRangefinder
from sim.wind.wind_field import WindField

logger = logging.getLogger(__name__)


def physics_factory(scenario: str | None, frame: str, heading_deg: float, wind: bool,
                    payload_kg: float) -> tuple[Callable[[], ArduPilotJsonPhysics], str]:
    """A factory of fresh vehicles (terrain, wind and rangefinder of `scenario`) and SITL's --home string."""
    terrain, make_wind, make_rf, home = None, None, None, "40.6,-3.9,700.0"
    if scenario:
        from scenarios.component_configs import rangefinder_config, wind_config
        from scenarios.overrides import find_scenario
        from scenarios.schema import load_scenario

        s = load_scenario(find_scenario(scenario))
        terrain = s.scene.terrain
        home = f"{s.flight.home_lat},{s.flight.home_lon},{s.flight.home_alt}"
        wcfg, rcfg, seed = wind_config(s), rangefinder_config(s), int(s.seed)
        make_wind = (lambda: WindField(wcfg, seed=seed)) if wind else None
        make_rf = lambda: LaserRangefinder(rcfg, np.random.default_rng(np.random.SeedSequence([seed, 12])))  # noqa: E731
    airframe = ardupilot_airframe(m600_pro(payload_kg), frame)
    config = PhysicsConfig(heading_deg=heading_deg)

    def make() -> ArduPilotJsonPhysics:
        return ArduPilotJsonPhysics(airframe, frame, terrain=terrain, wind=make_wind() if make_wind else None,
                                    rangefinder=make_rf() if make_rf else None, config=config)

    return make, f"{home},{heading_deg:g}"


def main(argv: list[str] | None = None) -> int:
    """Run the lockstep server until SIGINT / SIGTERM; prints the counters at the end."""
    ap = argparse.ArgumentParser(prog="python -m hil.twin.ardupilot_json", description=__doc__.split("\n")[0])
    ap.add_argument("--host", default="127.0.0.1", help="address to bind (default loopback)")
    ap.add_argument("--port", type=int, default=9002, help="UDP port SITL sends servo packets to (default 9002)")
    ap.add_argument("--scenario", default=None, help="scenario (terrain, wind, rangefinder, home), e.g. landmines")
    ap.add_argument("--frame", default="quad-x", choices=sorted(FRAMES), help="ArduPilot frame (default quad-x)")
    ap.add_argument("--heading", type=float, default=0.0, help="initial heading, deg clockwise from north")
    ap.add_argument("--payload-kg", type=float, default=4.0, help="GPR payload mass [kg] (default 4)")
    ap.add_argument("--no-wind", action="store_true", help="still air even with a scenario")
    ap.add_argument("--log-level", default="INFO")
    a = ap.parse_args(argv)
    logging.basicConfig(level=a.log_level.upper(), format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    make, home = physics_factory(a.scenario, a.frame, a.heading, not a.no_wind, a.payload_kg)
    f = ap_frame(a.frame)
    with ArduPilotJsonServer(make, a.host, a.port) as server:
        def _stop(signum: int, _frame: object) -> None:
            logger.info("signal %d: stopping", signum)
            server.stop()

        signal.signal(signal.SIGINT, _stop)
        signal.signal(signal.SIGTERM, _stop)
        print(f"twin listening on {server.address[0]}:{server.address[1]}; start SITL with "
              f"--model JSON:127.0.0.1 --home {home}  (FRAME_CLASS={f.frame_class}, FRAME_TYPE={f.frame_type})",
              flush=True)
        counters = server.serve()
    print(f"stopped: {counters}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
