"""The twin's virtual radar: truth history interpolation, and A-scans over a real pty that decode to what the
forward model gives at the true antenna positions of each trigger time (int16 counts x amplitude scale)."""

from __future__ import annotations

import math
import os
import time
import tty

import numpy as np
import pytest

from gprsar.forward.realisation_area import realisation_area
from gprsar.forward.synthesize import synthesize
from gprsar.radar.array_presets import array_preset
from hil.radar.client import RadarClient
from hil.radar.device import RadarDevice
from hil.radar.frame_format import AScanFrame
from hil.radar.serial_link import SerialLink
from hil.radar.settings import settings_for_preset
from hil.twin.truth_history import TruthHistory
from gprsar.forward.noise_floor import nadir_surface_echo
from hil.twin.virtual_radar import (RadarClock, SynthesisSpec, VirtualRadar, _synthesize, read_radar_truth,
                                    scenario_synthesis_spec, trigger_events)
from scenarios.schema import load_scenario

pytestmark = pytest.mark.timeout(120)


def test_truth_history_interpolates_inside_its_window_only():
    h = TruthHistory(capacity=100)
    for k in range(150):  # the first 50 fall out of the ring
        t = 0.01 * k
        h.append(t, np.array([t, 2 * t, 1.5]), np.array([1.0, 2.0, 0.0]), np.array([1.0, 0, 0, 0]))
    assert h.latest_t == pytest.approx(1.49)
    p, q = h.at(np.array([0.505, 1.2345]))
    assert np.allclose(p, [[0.505, 1.01, 1.5], [1.2345, 2.469, 1.5]], atol=1e-9) and np.allclose(q[:, 0], 1.0)
    assert h.at(np.array([0.45])) is None and h.at(np.array([1.5])) is None
    assert TruthHistory().at(np.array([0.0])) is None


def test_virtual_radar_frames_are_the_forward_model_at_the_true_pose(tmp_path):
    s = load_scenario("scenarios/regress-small.toml")
    x0, x1, y0, y1 = s.area.bounds
    pos, yaw = np.array([0.5 * (x0 + x1), 0.5 * (y0 + y1), 1.5]), 0.3
    q = np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])
    hist = TruthHistory()
    for k in range(2001):  # hovering there from t = 0 to 2000 s
        hist.append(float(k), pos, np.zeros(3), q)
    spec = SynthesisSpec(s.scene, s.radar, s.radar.array, s.seed, realisation_area(s.area.bounds),
                         nadir_surface_echo(s.scene.layers[0].eps_r, 1.5))
    triggers = []
    clock = RadarClock(offset_s=500.0, drift_ppm=40.0)
    vr = VirtualRadar(spec, hist, clock=clock, on_trigger=lambda t, c: triggers.append((t, c)), workers=0)
    g = vr.geometry
    ch0 = np.array(g.steps[0], dtype=np.int16)  # warm the kernels and the realisation cache first
    _synthesize(spec, pos + g.tx_offset_body[g.channels[ch0, 0]], pos + g.rx_offset_body[g.channels[ch0, 1]], ch0,
                np.repeat(q[None], 2, axis=0), 0)
    speedup, w0 = 4.0, time.monotonic()
    sim_now = lambda: 10.0 + (time.monotonic() - w0) * speedup  # noqa: E731
    master, slave = os.openpty()
    tty.setraw(slave)
    settings = settings_for_preset(s.radar.array, s.radar)
    device = RadarDevice(SerialLink(os.ttyname(slave)), vr.source, settings, speedup=speedup,
                         amplitude_scale=vr.amplitude_scale,
                         clock=vr.device_clock(speedup, sim_now), epoch=0.0, max_lag_cycles=50.0).start()
    client = RadarClient(SerialLink(master), ack_timeout=0.5, retries=2)
    try:
        client.configure(settings)
        client.start()
        frames = [f for f in client.frames(max_frames=24, idle_timeout=10.0) if isinstance(f, AScanFrame)]
        client.stop()
        print(f"virtual radar: {vr.counters.steps} steps in {vr.counters.calls} calls, "
              f"{vr.counters.synth_s / vr.counters.calls * 1e3:.1f} ms synthesis per call")
    finally:
        device.close()
        client.link.close()
        os.close(slave)
        os.close(master)
    assert device.error is None and len(frames) == 24
    assert vr.counters.no_pose == 0 and vr.counters.clipped == 0 and vr.counters.steps == 12
    # the trigger events: one per cycle, at the vehicle time of the cycle's first step
    first = [f for f in frames if f.step == 0]
    assert [c for _, c in triggers][:2] == [first[0].cycle, first[2].cycle]
    assert triggers[0][0] == pytest.approx(clock.vehicle_time(first[0].timestamp_us * 1e-6), abs=1e-9)
    assert 10.0 <= triggers[0][0] <= 10.0 + 30.0
    # each frame = the forward model at the true antennas of its trigger time, to half an int16 count
    row = {(int(a), int(b)): k for k, (a, b) in enumerate(g.channels)}
    cs, sn = math.cos(yaw), math.sin(yaw)
    rot = np.array([[cs, -sn, 0], [sn, cs, 0], [0, 0, 1]])
    cycle_rows = np.array([row[p] for j in range(settings.n_steps) for p in settings.step_channels(j)],
                          dtype=np.int16)  # a cycle is synthesised in one call, steps in order
    txc = pos + g.tx_offset_body[g.channels[cycle_rows, 0]] @ rot.T
    rxc = pos + g.rx_offset_body[g.channels[cycle_rows, 1]] @ rot.T
    for f in frames[:12]:
        assert f.amplitude_scale == pytest.approx(vr.amplitude_scale, rel=1e-6)  # carried by every frame
        k = [i for i, r in enumerate(cycle_rows) if (f.step * 2 <= i < f.step * 2 + 2)
             and tuple(g.channels[r]) == (f.tx, f.rx)][0]
        want = _synthesize(spec, txc, rxc, cycle_rows, np.repeat(q[None], 12, axis=0),
                           1 + f.cycle * len(g.steps))[k]
        got = f.physical_samples().astype(np.float64)
        assert np.abs(got - want).max() <= 0.5 * vr.amplitude_scale * (1 + 1e-5)
        assert np.abs(want).max() > 100 * vr.amplitude_scale  # real echoes, not an empty trace
    assert vr.counters.calls == 2  # one synthesis per switching cycle
    # its truth file: every A-scan synthesised, and one trigger event per step at the frames' vehicle times
    assert vr.save_truth(str(tmp_path / "truth.npz")) == 24
    te, step, cycle = trigger_events(read_radar_truth(tmp_path / "truth.npz"))
    sent = sorted({(f.cycle, f.step): clock.vehicle_time(f.timestamp_us * 1e-6) for f in frames}.items())
    assert list(zip(cycle, step)) == [k for k, _ in sent] and np.all(np.diff(te) > 0)
    assert np.allclose(te, [t for _, t in sent], atol=2e-6)  # the frames carry microseconds
    np.savez(tmp_path / "other.npz", t=te)
    with pytest.raises(ValueError, match="not a virtual-radar truth file: no cycle, step, channel, tx_pos"):
        read_radar_truth(tmp_path / "other.npz")
    cut = tmp_path / "cut.npz"
    cut.write_bytes((tmp_path / "truth.npz").read_bytes()[:300])  # a copy cut short
    with pytest.raises(ValueError, match="not a readable virtual-radar truth file"):
        read_radar_truth(cut)


def test_twin_and_offline_runner_synthesise_the_same_ground():
    """The twin's per-step synthesis (scenario_synthesis_spec) and the offline runner's whole-flight call see the
    same rough surface and stones: noise off, the same scans agree to float32 rounding. Realised over the bare
    survey area instead (as the runner did before), the ground differs."""
    s = load_scenario("scenarios/regress-small.toml", {"radar.snr_db": math.inf})
    g = array_preset(s.radar.array)
    spec = scenario_synthesis_spec(s)
    rng = np.random.default_rng(3)
    n = 36  # a flight's worth of scans spread over the area (the offline call realises over all of them)
    ref = np.column_stack([rng.uniform(0.0, 2.5, n), rng.uniform(0.0, 4.0, n), np.full(n, 1.5)])
    ch = (np.arange(n) % len(g.channels)).astype(np.int16)
    tx, rx = ref + g.tx_offset_body[g.channels[ch, 0]], ref + g.rx_offset_body[g.channels[ch, 1]]
    q = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    offline = synthesize(s.scene, s.radar, g, tx, rx, ch, q, seed=s.seed, area=realisation_area(s.area.bounds),
                         surface_ref=spec.surface_ref).samples
    bare = synthesize(s.scene, s.radar, g, tx, rx, ch, q, seed=s.seed, area=s.area.bounds,
                      surface_ref=spec.surface_ref).samples
    peak = float(np.abs(offline).max())
    for k in (0, 7, 19, 35):  # the twin synthesises a step's scans alone
        twin = _synthesize(spec, tx[k:k + 1], rx[k:k + 1], ch[k:k + 1], q[k:k + 1], 1 + k)[0]
        assert np.abs(twin - offline[k]).max() <= 1e-5 * peak
    assert np.abs(bare - offline).max() > 1e-2 * peak  # another area, another ground
