"""A short 2-sweep survey through the real wind and sensor models: realism range, determinism, tilt, outputs."""

import math

import numpy as np
import pytest

from gprsar.radar.array_presets import array_preset
from gprsar.scene import Terrain
from scenarios.figures import plot_flight_profile
from sim.flight.flight_log import FlightLog
from sim.flight.realism import flight_realism
from sim.flight.simulate import fly_survey
from sim.plan.survey_plan import SurveyPlan, Sweep
from sim.sense.imu import ImuConfig
from sim.sense.rangefinder import RangefinderConfig
from sim.sense.rtk import RtkConfig
from sim.wind.wind_field import WindConfig

PLAN = SurveyPlan("U-20", (0.0, 0.2, 0.0, 10.0), 1.5, 0.5, (Sweep(0, 0.0, -1.0, 11.0), Sweep(1, 0.2, 11.0, -1.0)))


def fly(seed, wind=None, terrain=Terrain(), **kwargs):
    return fly_survey(PLAN, terrain=terrain, wind=wind or WindConfig(), rtk=RtkConfig(),
                      rangefinder=RangefinderConfig(), imu=ImuConfig(), geometry=array_preset("array-3x4"),
                      seed=seed, **kwargs)


@pytest.fixture(scope="module")
def log_moderate():
    return fly(0)


def test_moderate_wind_realism_in_plausible_range(log_moderate):
    r = flight_realism(log_moderate)
    assert 0.02 < r["height_agl_std"] < 0.12  # seed 000 Sec. 3.1.1: sigma_h ~ 0.06 m
    assert abs(r["height_agl_mean"] - 1.5) < 0.05
    assert 0.005 < r["cross_track_rms"] < 0.10  # a few cm
    assert 0.4 < r["speed_mean"] < 0.6
    assert r["estimate_error_rms_h"] < 0.03
    assert 1.0 < r["wind_speed_mean"] < 6.0


def test_forward_backward_tilt_sign_differs():
    """In a steady crosswind the along-track lean flips with the flight direction, by the drag balance at v."""
    from sim.flight.airframe import AIR_DENSITY, GRAVITY, m600_pro

    log = fly(3, WindConfig(mean_speed=5.0, turbulence="none", random_gust_rate=0.0), heading="nose-forward")
    r = flight_realism(log)
    af = m600_pro()
    v = PLAN.speed
    drag = 0.5 * AIR_DENSITY * af.cda_x * v * v + af.rotor_drag_coeff * af.mass * GRAVITY * v
    expected = math.degrees(math.atan(drag / (af.mass * GRAVITY)))
    assert r["tilt_along_forward_deg"] == pytest.approx(expected, rel=0.25)
    assert r["tilt_along_backward_deg"] == pytest.approx(-expected, rel=0.25)
    assert r["pitch_forward_deg"] > 0 and r["pitch_backward_deg"] > 0  # nose-forward: nose down on both


def test_deterministic_per_seed(log_moderate):
    again = fly(0)
    assert np.array_equal(again.pos_enu, log_moderate.pos_enu)
    assert np.array_equal(again.rtk_pos_enu, log_moderate.rtk_pos_enu, equal_nan=True)
    other = fly(1)
    assert not np.allclose(other.pos_enu, log_moderate.pos_enu)


def test_calm_air_tracking():
    log = fly(2, WindConfig(mean_speed=0.0, turbulence="none", random_gust_rate=0.0))
    r = flight_realism(log)
    assert r["tracking_rms_on_estimate"] < 0.012  # what the controller holds (RTK white noise included)
    assert r["cross_track_rms"] < 0.015  # truth: adds the RTK error (0.5 cm white + 0.5 cm drift per axis)
    assert r["height_agl_std"] < 0.01


def test_log_save_load_and_plot(log_moderate, tmp_path):
    p = tmp_path / "flight.npz"
    log_moderate.save(p)
    back = FlightLog.load(p)
    assert np.array_equal(back.pos_enu, log_moderate.pos_enu) and back.meta["seed"] == 0
    assert back.planned_height_agl == log_moderate.planned_height_agl
    png = plot_flight_profile(log_moderate, PLAN, tmp_path / "profile.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    rtk_dt = np.diff(log_moderate.rtk_t_meas)
    assert np.allclose(rtk_dt, 1.0 / RtkConfig().rate_hz, atol=1e-9)
    assert np.allclose(log_moderate.rtk_t_avail - log_moderate.rtk_t_meas, RtkConfig().latency_s)
    assert np.isnan(log_moderate.rf_range).mean() < 0.05
    assert math.isclose(log_moderate.meta["control_rate_hz"], 100.0)


def test_flight_log_rejects_mismatched_rows(log_moderate):
    import dataclasses

    with pytest.raises(ValueError, match="rows"):
        dataclasses.replace(log_moderate, height_agl_true=log_moderate.height_agl_true[:-1])


def test_trigger_positions_on_a_flown_path_match_the_rtk_error(log_moderate):
    from sim.trigger.radar_trigger import radar_timeline

    rtk = RtkConfig()
    tl = radar_timeline(log_moderate, array_preset("array-3x4"), seed=0)
    assert np.all(tl.sweep >= 0) and tl.n > 1500
    err = tl.tx_pos - tl.tx_pos_true
    # white noise interpolated between fixes (2/3 of its variance) + slow drift, + attitude errors on the lever
    for k, (white, drift) in enumerate(((rtk.sigma_h, rtk.drift_sigma_h),) * 2 + ((rtk.sigma_v, rtk.drift_sigma_v),)):
        assert 0.7 * math.sqrt(2 / 3) * white < np.std(err[:, k]) < 1.5 * math.sqrt(2 / 3 * white**2 + drift**2)
        assert np.sqrt(np.mean(err[:, k] ** 2)) < 3.0 * math.sqrt(white**2 + drift**2)
    ok = np.isfinite(tl.height_agl)
    assert np.std(tl.height_agl[ok] - tl.height_agl_true[ok]) < 2 * RangefinderConfig().sigma
