"""The twin's BATTERY_STATUS follows the survey planner's battery model (sim.plan.battery), not a constant of its own."""

import pytest

from hil.twin.telemetry import Battery
from sim.plan.battery import BatterySpec
from tests.twin_helpers import make_twin
from tests.udp_ports import free_udp_port


def test_hover_power_is_the_planners():
    v = make_twin(free_udp_port())
    try:
        af = v.driver.core.airframe
        b = v.telemetry.battery
        spec = BatterySpec(capacity_wh=b.capacity_wh, mass_kg=af.mass, n_rotors=af.n_rotors)
        assert b.hover_w == pytest.approx(spec.power_w(), rel=1e-12)
    finally:
        v.close()


def test_drain_at_hover_matches_the_planners_endurance():
    spec = BatterySpec(capacity_wh=400.0, mass_kg=13.5)
    b = Battery(spec.capacity_wh, spec.power_w())
    b.drain(spec.endurance_s(), 1.0)  # the planner's endurance at hover thrust uses its usable energy
    assert b.used_wh == pytest.approx(spec.usable_wh)
    assert b.remaining == pytest.approx(1.0 - spec.usable_fraction)
    b.drain(1e6, 1.0)
    assert b.remaining == 0.0 and b.voltage == pytest.approx(b.cells * 3.5)
