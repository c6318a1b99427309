"""Both ends of the radar link over a real pseudo-terminal: control with ACK / NAK / retries, paced streaming."""

from __future__ import annotations

import math
import os
import time
import tty
from dataclasses import dataclass, replace

import numpy as np
import pytest

from hil.radar.client import RadarClient, RadarNak, RadarTimeout
from hil.radar.device import RadarDevice, ramp_pattern, StepRequest
from hil.radar.frame_format import AScanFrame, DeviceState, MsgType, Nak, Reason, Start, encode, pack_frame
from hil.radar.link_budget import LinkBudgetError
from hil.radar.serial_link import SerialLink
from hil.radar.settings import RadarSettings, SampleFormat, SampleKind, settings_for_preset

pytestmark = pytest.mark.timeout(60)
ARRAY = settings_for_preset("array-3x4")


@dataclass
class Bench:
    device: RadarDevice | None
    client: RadarClient
    slave_path: str


@pytest.fixture
def pty_pair():
    master, slave = os.openpty()
    tty.setraw(slave)  # raw before either end opens it: no echo, no line editing
    opened = []
    yield master, os.ttyname(slave), opened
    for thing in reversed(opened):
        thing.close()
    os.close(slave)
    os.close(master)


def make_bench(pty_pair, device_cls=RadarDevice, start_device=True, **device_kw) -> Bench:
    """Device on the slave path (opened by name, as /dev/ttyUSB0 would be), client on the master fd."""
    master, path, opened = pty_pair
    device = None
    if start_device:
        device = device_cls(SerialLink(path), **device_kw).start()
        opened.append(device)
    client = RadarClient(SerialLink(master), ack_timeout=0.5, retries=2)
    opened.append(client.link)
    return Bench(device, client, path)


def test_control_round_trip(pty_pair):
    b = make_bench(pty_pair, settings=RadarSettings(n_samples=256))
    c = b.client
    st = c.status()
    assert st.state == DeviceState.IDLE and st.settings.n_samples == 256
    assert c.configure(ARRAY).acked_type == MsgType.CONFIGURE
    st = c.status()
    assert st.settings == ARRAY and st.frames_sent == 0
    c.start()
    c.start()  # idempotent
    assert c.status().state == DeviceState.STREAMING
    c.stop()
    st = c.status()
    assert st.state == DeviceState.IDLE and st.rx_errors == 0
    assert c.counters.retries == 0 and c.counters.naks == 0
    assert c.link.parser.counters.crc_errors == 0 and c.link.parser.counters.seq_gaps == 0


def test_refusals(pty_pair):
    b = make_bench(pty_pair)
    c = b.client
    with pytest.raises(LinkBudgetError):  # refused before anything is sent
        c.configure(settings_for_preset("single-1x2"))
    assert c.counters.requests == 0
    c.check_baud = False
    with pytest.raises(RadarNak, match="LINK_TOO_SLOW") as e:  # the device checks the same budget
        c.configure(settings_for_preset("single-1x2"))
    assert e.value.nak.reason == Reason.LINK_TOO_SLOW
    c.start()
    with pytest.raises(RadarNak, match="BUSY"):
        c.configure(ARRAY)
    c.stop()
    c.configure(ARRAY)
    # an unknown message type and a malformed body are NAKed with the request's sequence number
    for raw_type, body, reason in ((0x55, b"", Reason.UNKNOWN_TYPE), (MsgType.START, b"x", Reason.MALFORMED)):
        seq = c.link.next_seq()
        c.link.send_raw(pack_frame(raw_type, seq, body))
        deadline = time.monotonic() + 2.0
        naks = []
        while not naks and time.monotonic() < deadline:
            naks = [m for m in c.link.receive(0.1) if isinstance(m, Nak)]
        assert naks and (naks[0].acked_seq, naks[0].acked_type, naks[0].reason) == (seq, raw_type, reason)
    assert c.status().rx_errors == 2


def test_radar_specific_refusal(pty_pair):
    def only_int16(s: RadarSettings) -> Reason:
        return Reason.OK if s.sample_format == SampleFormat.INT16 else Reason.UNSUPPORTED_FORMAT

    b = make_bench(pty_pair, accept=only_int16)
    with pytest.raises(RadarNak, match="UNSUPPORTED_FORMAT"):
        b.client.configure(replace(ARRAY, n_samples=256, sample_format=SampleFormat.FLOAT32))
    b.client.configure(ARRAY)
    assert b.client.status().settings == ARRAY


class DeafDevice(RadarDevice):
    """Ignores the first `deaf` control messages (as if they were lost on the line)."""

    deaf = 1

    def handle(self, msg):
        if self.deaf > 0:
            self.deaf -= 1
            return
        super().handle(msg)


def test_lost_request_is_retransmitted(pty_pair):
    b = make_bench(pty_pair, device_cls=DeafDevice)
    b.client.ack_timeout = 0.2
    b.client.start()
    assert b.client.counters.retries == 1
    assert b.device.link.parser.counters.seq_repeats == 1  # the retry is the same frame, same sequence number
    assert b.device.state == DeviceState.STREAMING
    b.client.stop()


def test_no_device_times_out_in_bounded_time(pty_pair):
    master, path, opened = pty_pair
    silent = SerialLink(path)  # someone holds the port open but never answers
    opened.append(silent)
    b = make_bench(pty_pair, start_device=False)
    b.client.ack_timeout = 0.1
    t = time.monotonic()
    with pytest.raises(RadarTimeout):
        b.client.status()
    assert time.monotonic() - t < 2.0
    assert (b.client.counters.retries, b.client.counters.ack_timeouts) == (2, 1)
    assert list(b.client.frames(idle_timeout=0.1)) == [] and b.client.counters.frame_timeouts == 1
    # a frame cut off by the sender is abandoned after the link's frame timeout; the next one is kept
    frame = encode(AScanFrame(5, 0, 0, 6, 0, 0, np.arange(512, dtype="<i2")), 0)
    silent.send_raw(frame[:300])
    assert list(b.client.frames(idle_timeout=0.5)) == []
    assert b.client.link.counters.partial_timeouts == 1 and b.client.link.parser.counters.truncated == 1
    silent.send_raw(encode(AScanFrame(6, 0, 1, 6, 1, 0, np.arange(512, dtype="<i2")), 1))
    got = list(b.client.frames(idle_timeout=0.5))
    assert [f.timestamp_us for f in got] == [6] and b.client.link.parser.pending == 0


def expected_order(n_frames: int):
    """(cycle, step, tx, rx) of the first n_frames frames of the array's switching cycle."""
    out = []
    for k in range(n_frames):
        step_global = k // 2
        cycle, step = divmod(step_global, ARRAY.n_steps)
        tx, rx = ARRAY.step_channels(step)[k % 2]
        out.append((cycle, step, tx, rx))
    return out


def test_pty_carries_the_array_cadence(pty_pair):
    """12 x 512 int16 per 280 ms, run 4x faster: every frame arrives, in order, intact, none dropped."""
    n_cycles = 15
    b = make_bench(pty_pair, speedup=4.0, max_lag_cycles=5.0)
    c = b.client
    c.configure(ARRAY)
    c.start()
    got = list(c.frames(max_frames=12 * n_cycles, idle_timeout=2.0))
    c.stop()
    rest = list(c.frames(idle_timeout=0.3))  # what was sent before STOP took effect; then it returns
    st = c.status()
    assert len(got) == 12 * n_cycles
    assert st.frames_dropped == 0 and st.frames_sent == len(got) + len(rest)
    frames = got + rest
    assert [(f.cycle, f.step, f.tx, f.rx) for f in frames] == expected_order(len(frames))
    t0 = frames[0].timestamp_us
    step_us = ARRAY.cycle_period_us / ARRAY.n_steps
    for k, f in enumerate(frames):
        assert f.timestamp_us == int(round(t0 + (k // 2) * step_us))
        req = StepRequest(f.cycle, f.step, f.timestamp_us, ARRAY.step_channels(f.step), ARRAY)
        np.testing.assert_array_equal(f.samples, ramp_pattern(req, f.tx, f.rx))
        assert f.samples.dtype == np.dtype("<i2") and f.steps_per_cycle == 6 and f.sample_interval_ps == 50.0
    pc = c.link.parser.counters
    assert (pc.crc_errors, pc.seq_gaps, pc.bytes_discarded, pc.truncated) == (0, 0, 0, 0)


def test_physical_source_is_block_scaled_and_the_kind_carried(pty_pair):
    """A source of physical float values on an int16 link: each A-scan gets its own scale; kind as configured."""
    settings = replace(ARRAY, n_samples=128, sample_kind=SampleKind.RAW_MSEQUENCE)

    def physical(req: StepRequest) -> list[np.ndarray]:  # amplitudes that differ by 10^4 between steps
        t = np.arange(req.settings.n_samples)
        return [np.sin(0.1 * t + rx) * 10.0 ** (req.step - 3) for _tx, rx in req.channels]

    b = make_bench(pty_pair, source=physical, speedup=8.0, max_lag_cycles=5.0)
    c = b.client
    c.configure(settings)
    assert c.status().settings.sample_kind is SampleKind.RAW_MSEQUENCE
    c.start()
    got = list(c.frames(max_frames=12, idle_timeout=2.0))
    c.stop()
    assert len(got) == 12
    scales = set()
    for f in got:
        req = StepRequest(f.cycle, f.step, f.timestamp_us, settings.step_channels(f.step), settings)
        ref = physical(req)[[rx for _tx, rx in req.channels].index(f.rx)]
        assert f.sample_kind is SampleKind.RAW_MSEQUENCE and f.samples.dtype == np.dtype("<i2")
        assert int(np.abs(f.samples).max()) >= 32766  # the full int16 range, whatever the amplitude
        tol = 0.5 * f.amplitude_scale + 1e-6 * 10.0 ** (f.step - 3)  # half a step, plus float32 rounding
        np.testing.assert_allclose(f.physical_samples(), ref, rtol=0, atol=tol)
        scales.add(f.amplitude_scale)
    assert len(scales) >= 6  # a scale per A-scan, not one per configuration


def test_device_calibration_scale_on_wire_format_samples(pty_pair):
    b = make_bench(pty_pair, amplitude_scale=2.5e-5, speedup=8.0)
    c = b.client
    c.configure(replace(ARRAY, n_samples=64))
    c.start()
    got = list(c.frames(max_frames=4, idle_timeout=2.0))
    c.stop()
    assert len(got) == 4
    assert all(f.amplitude_scale == float(np.float32(2.5e-5)) and f.sample_kind is SampleKind.IMPULSE_RESPONSE
               for f in got)


def test_garbage_on_the_line_costs_no_frame(pty_pair):
    b = make_bench(pty_pair, speedup=8.0, max_lag_cycles=5.0)  # 343 frames/s, 8x the array's cadence
    c = b.client
    c.configure(ARRAY)
    c.start()
    rng = np.random.default_rng(5)
    injected = 0
    got = []
    for _ in range(20):
        junk = rng.integers(0, 256, int(rng.integers(1, 400)), dtype=np.uint8).tobytes()
        b.device.link.send_raw(junk)  # whole, between two frames (the link's write lock)
        injected += len(junk)
        got += list(c.frames(max_frames=30, idle_timeout=2.0))
    c.stop()
    got += list(c.frames(idle_timeout=0.3))
    pc = c.link.parser.counters
    assert len(got) >= 600 and pc.seq_gaps == 0 and pc.crc_errors == 0
    assert pc.bytes_discarded == injected and pc.resyncs >= 1
    assert [(f.cycle, f.step, f.tx, f.rx) for f in got] == expected_order(len(got))


def test_free_running_device(pty_pair):
    """Infinite speedup: frames as fast as the pty takes them, timestamps still on the nominal schedule."""
    b = make_bench(pty_pair, speedup=math.inf)
    b.client.configure(ARRAY)
    b.client.start()
    got = list(b.client.frames(max_frames=1200, idle_timeout=2.0))
    b.client.stop()
    assert len(got) == 1200 and b.client.link.parser.counters.seq_gaps == 0
    assert [(f.cycle, f.step, f.tx, f.rx) for f in got] == expected_order(1200)
    assert got[-1].timestamp_us - got[0].timestamp_us == int(round(599 * ARRAY.step_period_us))
    assert b.client.status().frames_dropped == 0


def test_client_on_the_slave_path(pty_pair):
    """The twin's layout: the virtual radar holds the master, the bench opens the slave path like /dev/ttyUSB0."""
    master, path, opened = pty_pair
    device = RadarDevice(SerialLink(master), speedup=8.0).start()
    opened.append(device)
    client = RadarClient(SerialLink(path))
    opened.append(client.link)
    client.configure(ARRAY)
    client.start()
    got = list(client.frames(max_frames=24, idle_timeout=2.0))
    client.stop()
    assert [(f.cycle, f.step, f.tx, f.rx) for f in got] == expected_order(24)


def test_restart_begins_a_new_cycle(pty_pair):
    b = make_bench(pty_pair, speedup=8.0)
    c = b.client
    c.start()
    first = list(c.frames(max_frames=6, idle_timeout=2.0))  # steps 0..2 of cycle 0
    c.stop()
    first += list(c.frames(idle_timeout=0.3))
    c.start()
    again = next(c.frames(max_frames=1, idle_timeout=2.0))
    c.stop()
    last = first[-1]
    assert (again.cycle, again.step) == (last.cycle + 1, 0)  # never a second "cycle 0, step 0"
    assert again.timestamp_us > last.timestamp_us


def test_device_that_falls_behind_drops_whole_steps(pty_pair):
    """A stalled device (its clock jumps 3.4 cycles ahead) skips the late steps, counts them, sends the rest."""
    master, path, opened = pty_pair
    now = [0.0]
    small = replace(ARRAY, n_samples=64)  # 21 steps of frames fit the pty buffer without a reader
    device = RadarDevice(SerialLink(path), settings=small, clock=lambda: now[0], max_lag_cycles=1.0)
    opened.append(device)
    host = SerialLink(master)
    opened.append(host)
    device.handle(Start(seq=0))
    device.run_once(max_wait=0.0)  # step 0 is due at once
    now[0] = 3.4 * 0.280  # 3.4 cycles = 20.4 steps later: steps 1..20 are due
    device.run_once(max_wait=0.0)
    c = device.counters
    # every due step is either sent or dropped; the device keeps at most one cycle (6 steps) of lag:
    # steps 1..14 dropped, 15..20 sent
    assert c.frames_sent + c.frames_dropped == 2 * 21
    assert c.frames_dropped == 2 * 14 and c.frames_sent == 2 * 7
    got = []
    deadline = time.monotonic() + 2.0
    while time.monotonic() < deadline and len(got) < c.frames_sent:
        got += [m for m in host.receive(0.1) if isinstance(m, AScanFrame)]
    assert [f.step for f in got[::2]] == [0, 3, 4, 5, 0, 1, 2]  # step 0, then steps 15..20 (15 = cycle 2 step 3)
    assert [f.cycle for f in got[::2]] == [0, 2, 2, 2, 3, 3, 3]
