"""U-dx / 3X-dx sweep patterns (seed 001 Sec. II-C, Table I counts) and the flight-time model."""

import math
from pathlib import Path
from typing import get_args

import numpy as np
import pytest

from gprsar.radar.array_presets import array_preset
from gprsar.scene import C0
from sim.plan.flight_time import (FlightTimeModel, mission_time, quintic_peak_accel, trapezoid_time,
                                  transition_duration)
from sim.plan.heading import DEFAULT_HEADING, HEADINGS, Heading, check_heading
from sim.plan.survey_plan import Sweep, SurveyPlan
from sim.plan.sweep_patterns import (cmp_offsets_across, parse_area, parse_scheme, plan_survey,
                                     sweep_count_edge_to_edge)

A3X4 = array_preset("array-3x4")
DOMAIN = (-0.4, 0.4, -0.4, 0.4)  # seed 001 Sec. IV: 0.8 m x 0.8 m
LAM_HALF = C0 / 3e9 / 2


# The scheme grammar, in one place: the planner's parser and the scenario schema's flight.scheme check must
# accept and reject exactly the same strings.
GOOD_SCHEMES = [("U-20", "U", 0.20), ("3X-40", "3X", 0.40), ("3x-80", "3X", 0.80), ("u-20", "U", 0.20),
                ("U-5", "U", 0.05), ("U-2.5", "U", 0.025), (" U-12.5cm ", "U", 0.125), ("U-20 cm", "U", 0.20),
                ("3X-40CM", "3X", 0.40), ("U-0.5", "U", 0.005), ("U-007", "U", 0.07), ("U-10.0", "U", 0.10)]
BAD_SCHEMES = ["U20", "Y-20", "X-20", "Z-9", "U-0", "U-0.0", "U-00", "3X-0 cm", "", "U--5", "3X-", "U-20m",
               "2X-40", "U-.5", "U-5.", "U - 20", "U-+20", "U-20 mm", "U-20 cm cm", "U-2e1", "U-\u0662\u0660"]


@pytest.mark.parametrize("text, kind, dx", GOOD_SCHEMES)
def test_parse_scheme_good(text, kind, dx):
    k, d = parse_scheme(text)
    assert k == kind and d == pytest.approx(dx, rel=1e-15)


@pytest.mark.parametrize("text", BAD_SCHEMES)
def test_parse_scheme_bad(text):
    with pytest.raises(ValueError, match="scheme"):
        parse_scheme(text)


def test_scenario_schema_accepts_exactly_the_parser_grammar():
    from gprsar.config.validator import ConfigError
    from scenarios.schema import load_scenario

    minimal = Path(__file__).resolve().parents[1] / "scenarios" / "examples" / "minimal.toml"
    for text, kind, dx in GOOD_SCHEMES:
        f = load_scenario(minimal, {"SCHEME": text}).flight
        assert (f.scheme, f.scheme_kind, f.dx) == (text, kind, parse_scheme(text)[1])
    for text in BAD_SCHEMES:
        with pytest.raises(ConfigError) as e:
            load_scenario(minimal, {"SCHEME": text})
        assert [p.path for p in e.value.problems] == ["flight.scheme"], text
        assert "dx > 0" in e.value.problems[0].expected


def test_parse_scheme_not_a_string():
    with pytest.raises(ValueError, match="string"):
        parse_scheme(20)


@pytest.mark.parametrize("scheme, n", [("U-40", 3), ("U-20", 7), ("3X-80", 3), ("3X-40", 9)])
def test_table1_sweep_counts(scheme, n):
    plan = plan_survey(DOMAIN, scheme, A3X4, 1.5, 0.5, margin_across=0.0)
    assert len(plan.sweeps) == n


def test_flight_sweep_counts_edge_to_edge():
    # seed 001 Sec. VI: 24 sweeps for U-20, 36 for 3X-40, 91 for a 5 cm single-channel survey of 4.5 m
    assert sweep_count_edge_to_edge("U-20", 4.5) == 24
    assert sweep_count_edge_to_edge("3X-40", 4.5) == 36
    assert sweep_count_edge_to_edge("U-5", 4.5) == 91


def test_uniform_spacing_and_centring():
    plan = plan_survey((0.0, 4.5, 0.0, 12.0), "U-20", A3X4, 1.5, 0.5)
    x = plan.sweep_x()
    assert np.allclose(np.diff(x), 0.20, atol=1e-12)
    assert np.isclose(0.5 * (x[0] + x[-1]), 2.25)  # lattice centred on the area


def test_3x_spacing():
    plan = plan_survey((0.0, 4.5, 0.0, 12.0), "3X-40", A3X4, 1.5, 0.5)
    d = np.diff(plan.sweep_x())
    groups = [g for g in range(len(d)) if d[g] > 2 * LAM_HALF]
    assert np.allclose(d[groups], 0.40 - 2 * LAM_HALF, atol=1e-12)  # jump between groups dx - lambda_min
    small = np.delete(d, groups)
    assert np.allclose(small, LAM_HALF, atol=1e-12)
    assert len(plan.sweeps) % 3 == 0


def test_alternating_directions_and_margins():
    m = 0.8
    plan = plan_survey((0.0, 2.0, 1.0, 5.0), "U-20", A3X4, 1.5, 0.5, margin_along=m)
    for i, s in enumerate(plan.sweeps):
        assert s.index == i
        assert s.direction == (1 if i % 2 == 0 else -1)
        assert s.length == pytest.approx(4.0 + 2 * m)
        assert min(s.y_start, s.y_end) == pytest.approx(1.0 - m)
        assert max(s.y_start, s.y_end) == pytest.approx(5.0 + m)
        assert s.flight == 0
    assert np.all(np.diff(plan.sweep_x()) > 0)  # boustrophedon from the west edge


def test_cmp_order_flips_with_direction():
    fwd = cmp_offsets_across(A3X4, 1)
    bwd = cmp_offsets_across(A3X4, -1)
    y_body = A3X4.cmp_offsets_body()[:, 1]
    assert np.allclose(fwd, -y_body)  # heading north: body y (left) points west (-x)
    assert np.allclose(bwd, y_body)
    # TX1-RX1 (channel 0, the left-most CMP) is west of the centre going north, east going south
    assert fwd[0] < 0 < bwd[0]
    with pytest.raises(ValueError):
        cmp_offsets_across(A3X4, 0)


@pytest.mark.parametrize("scheme", ["U-20", "3X-40"])
def test_cmp_paths_cover_area(scheme):
    area = (0.0, 4.5, 0.0, 12.0)
    plan = plan_survey(area, scheme, A3X4, 1.5, 0.5)
    tracks = np.sort(np.concatenate([s.x + cmp_offsets_across(A3X4, s.direction) for s in plan.sweeps]))
    inside = tracks[(tracks >= area[0]) & (tracks <= area[1])]
    spacing = 0.4 / 3
    assert inside[0] - area[0] <= spacing and area[1] - inside[-1] <= spacing
    assert np.max(np.diff(inside)) <= spacing / 2 + 1e-9  # denser than the 13.3 cm CMP pitch of one pass


def test_margin_across_adds_sweeps():
    n0 = len(plan_survey(DOMAIN, "U-20", A3X4, 1.5, 0.5).sweeps)
    n1 = len(plan_survey(DOMAIN, "U-20", A3X4, 1.5, 0.5, margin_across=0.3).sweeps)
    assert n1 > n0


def test_single_1x2_u5():
    g = array_preset("single-1x2")
    plan = plan_survey((0.0, 4.5, 0.0, 12.0), "U-5", g, 1.5, 0.75)
    assert np.allclose(np.diff(plan.sweep_x()), 0.05)
    tracks = np.concatenate([s.x + cmp_offsets_across(g, s.direction) for s in plan.sweeps])
    assert tracks.min() <= 0.0 and tracks.max() >= 4.5


@pytest.mark.parametrize("kwargs, msg", [
    (dict(area=(1.0, 0.0, 0.0, 1.0)), "area"),
    (dict(area=(0.0, 1.0, 0.0)), "area"),
    (dict(height_agl=0.0), "height_agl"),
    (dict(speed=-1.0), "speed"),
    (dict(margin_along=-0.1), "margin_along"),
    (dict(scheme="Z-3"), "scheme"),
    (dict(scheme="3X-8"), "lambda_min"),
])
def test_plan_survey_bad_input(kwargs, msg):
    args = dict(area=DOMAIN, scheme="U-20", geometry=A3X4, height_agl=1.5, speed=0.5)
    args.update(kwargs)
    with pytest.raises(ValueError, match=msg):
        plan_survey(**args)


def test_parse_area():
    assert parse_area("4.5x12") == (0.0, 4.5, 0.0, 12.0)
    assert parse_area("-0.4,0.4,-0.4,0.4") == DOMAIN
    for bad in ("4.5", "4.5x", "0,1,2", "1,0,0,1", "axb"):
        with pytest.raises(ValueError, match="area"):
            parse_area(bad)


# ---------------------------------------------------------------- flight time

def test_trapezoid_closed_form():
    assert trapezoid_time(10.0, 2.0, 1.0) == pytest.approx(10 / 2 + 2 / 1)
    assert trapezoid_time(1.0, 2.0, 1.0) == pytest.approx(2 * math.sqrt(1.0))
    with pytest.raises(ValueError):
        trapezoid_time(-1.0, 1.0, 1.0)


def _dense_peak(p0, v0, p1, v1, T):
    """Slow reference: solve the quintic directly and sample its acceleration densely."""
    M = np.array([[T**3, T**4, T**5], [3 * T**2, 4 * T**3, 5 * T**4], [6 * T, 12 * T**2, 20 * T**3]])
    c3, c4, c5 = np.linalg.solve(M, [p1 - p0 - v0 * T, v1 - v0, 0.0])
    t = np.linspace(0, T, 20001)
    return np.max(np.abs(6 * c3 * t + 12 * c4 * t**2 + 20 * c5 * t**3))


def test_quintic_peak_accel_vs_dense_sampling():
    rng = np.random.default_rng(3)
    for _ in range(50):
        p0, p1 = rng.uniform(-2, 2, 2)
        v0, v1 = rng.uniform(-1, 1, 2)
        T = rng.uniform(0.5, 6)
        assert quintic_peak_accel(p0, v0, p1, v1, T) == pytest.approx(_dense_peak(p0, v0, p1, v1, T), rel=1e-5)
    # rest-to-rest minimum jerk: peak acceleration 10/sqrt(3) D / T^2
    assert quintic_peak_accel(0, 0, 2.0, 0, 3.0) == pytest.approx(10 / math.sqrt(3) * 2.0 / 9.0)


def test_transition_duration_rest_to_rest_closed_form():
    D, a = 0.2, 0.5
    T = transition_duration((0, 0), (0, 0), (D, 0), (0, 0), a)
    assert T == pytest.approx(math.sqrt(10 * D / (math.sqrt(3) * a)), rel=2e-3)


def _ref_duration(p0, v0, p1, v1, a):
    """Slow reference: bisect T on the dense-sampled peak acceleration of both axes (to 1e-5 relative)."""
    def ok(T):
        return max(_dense_peak(p0[i], v0[i], p1[i], v1[i], T) for i in range(2)) <= a

    lo, hi = 0.5, 0.5
    for _ in range(20):  # bounded doubling
        if ok(hi):
            break
        lo, hi = hi, 2 * hi
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if ok(mid) else (mid, hi)
    return hi


def test_mission_time_two_sweep_plan():
    v, a, L, dx = 0.5, 0.5, 6.0, 0.2
    sweeps = (Sweep(0, 0.0, 0.0, L), Sweep(1, dx, L, 0.0))
    plan = SurveyPlan("U-20", (0.0, dx, 0.0, L), 1.5, v, sweeps)
    m = FlightTimeModel(accel_max=a, hold_start=3.0, hold_end=1.0, heading="fixed")
    ft = mission_time(plan, m)
    run = v * v / a
    t_in = _ref_duration((0, -run), (0, 0), (0, 0), (0, v), a)
    t_turn = _ref_duration((0, L), (0, v), (dx, L), (0, -v), a)
    t_out = _ref_duration((dx, 0), (0, -v), (dx, -run), (0, 0), a)
    expected = 3.0 + t_in + 2 * L / v + t_turn + t_out + 1.0
    assert ft.total_s == pytest.approx(expected, rel=2e-3)
    assert ft.sweeps_s == pytest.approx(2 * L / v)
    assert ft.per_flight_s == pytest.approx((ft.total_s,))
    # nose-forward: the 180 deg yaw reversal (min-jerk, peak rate 1.875 pi / T <= 0.5 rad/s) sets the turn
    nf = mission_time(plan, FlightTimeModel(accel_max=a, heading="nose-forward", yaw_rate_max=0.5))
    assert nf.turns_s == pytest.approx(max(t_turn, 1.875 * math.pi / 0.5), rel=2e-3)


def test_takeoff_landing_legs():
    plan = plan_survey((0.0, 1.0, 0.0, 4.0), "U-20", A3X4, 1.5, 0.5)
    t0 = mission_time(plan).total_s
    m = FlightTimeModel(takeoff_landing=True, home_enu=(0.0, 0.0))
    ft = mission_time(plan, m)
    assert ft.takeoff_landing_s > 0
    assert ft.total_s == pytest.approx(t0 + ft.takeoff_landing_s)


def test_flight_time_matches_flight_twin():
    from sim.flight.reference import build_reference

    plan = plan_survey((0.0, 1.2, 0.0, 4.0), "3X-40", A3X4, 1.5, 0.5)
    # the twin picks transition durations on a 2 % grid, never shorter than the exact minimum
    for heading in HEADINGS:  # one spelling for the planner and the twin
        path = build_reference(plan, heading=heading)
        assert path.heading == heading
        assert mission_time(plan, FlightTimeModel(heading=heading)).total_s == pytest.approx(path.duration, rel=0.02)
    # and one default: both model the same heading when none is given
    assert build_reference(plan).heading == FlightTimeModel().heading == DEFAULT_HEADING == "fixed"
    assert mission_time(plan, FlightTimeModel()).total_s == pytest.approx(build_reference(plan).duration, rel=0.02)


def test_heading_literal_default_and_check():
    from scenarios.schema import FLIGHT

    assert HEADINGS == get_args(Heading) == ("fixed", "nose-forward")
    assert FLIGHT.entry("heading").choices == HEADINGS and FLIGHT.entry("heading").default == DEFAULT_HEADING
    assert [check_heading(h) for h in HEADINGS] == list(HEADINGS)
    for bad in ("nose_forward", "Fixed", "sideways", ""):
        with pytest.raises(ValueError, match="heading must be one of 'fixed', 'nose-forward'"):
            check_heading(bad)
        with pytest.raises(ValueError, match="heading"):
            FlightTimeModel(heading=bad)


def test_flight_time_model_bad_input():
    with pytest.raises(ValueError, match="accel_max"):
        FlightTimeModel(accel_max=0.0)
    with pytest.raises(ValueError, match="hold_start"):
        FlightTimeModel(hold_start=-1.0)
