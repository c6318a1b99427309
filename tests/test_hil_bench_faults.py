"""Faults during a bench recording, loopback only, each bounded in time.

1. The MAVLink link drops everything for 5 s of the vehicle's clock mid-sweep (a cuttable UDP relay between the
   twin and the bench, cut and restored on the twin's own time_boot_ms, so the gap is the same whatever the
   machine's load): the recording goes on over the pty, the frames in the gap are written LINK_GAP | POS_NONE
   with zero positions, those outside it unflagged, the link is declared lost and comes back, the survey and
   the products are complete.
2. The radar's serial line through a pty-to-pty relay that damages frames (garbage, false sync words, flipped
   bits, truncations, dropped bytes and frames), goes silent, and unplugs and replugs the port: against
   RadarClient + RadarDevice (every intact frame kept, sample-exact, every parser counter equal to what the
   relay did) and during a whole bench session against the twin.
3. The bench process killed with SIGKILL mid-survey: dataset.h5 reads back with every chunk reported complete,
   bench.tlog and radar.bin up to the last second before the kill; whether the twin outlives its killed parent.

Speeds: the twin at SPEEDUP 10 (the bench's wall-clock timeouts scaled by it where a fault is timed in vehicle
seconds); the small lane tests/data/scenarios/bench-faults.toml (5 sweeps of 5 m, ~100 s of flight).
"""

from __future__ import annotations

import dataclasses
import json
import logging
import os
import signal
import subprocess
import sys
import time
import tty
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gprsar.io import flags as F
from gprsar.io.dataset import DatasetReader, IncompleteDatasetWarning, read_dataset
from hil.bench.session import BenchConfig, mission_of, run_session
from hil.bench.twin_session import TwinProcess
from hil.radar.client import RadarClient
from hil.radar.device import RadarDevice, StepRequest, ramp_pattern
from hil.radar.frame_format import AScanFrame
from hil.radar.serial_link import LinkError, SerialLink
from hil.radar.settings import settings_for_preset
from hil.radar.stream_parser import StreamParser
from scenarios.runner import process_scenario_dataset
from scenarios.schema import load_scenario
from tests.fault_relays import FAULT_KINDS, CuttableRelay, PtyFaultRelay, open_raw
from tests.udp_ports import free_udp_port

pytestmark = pytest.mark.timeout(300)
logger = logging.getLogger(__name__)

ROOT = Path(__file__).resolve().parent.parent
SCENARIO = Path(__file__).parent / "data" / "scenarios" / "bench-faults.toml"
SPEEDUP = 10.0
ARRAY = settings_for_preset("array-3x4")
POSE_TYPES = ("LOCAL_POSITION_NED", "ATTITUDE_QUATERNION")
GAP_S = 5.0  # the MAVLink cut [s of vehicle time]
EDGE_S = 2e-3  # frames this close to the last / first pose sample around a gap may go either way [s]
MAX_GAP_S = 0.5  # the recorder's longest telemetry gap bridged (BenchRecorder max_gap_s) [s]


def report(name: str, figures: dict[str, Any]) -> None:
    """Log the measured figures of a test (and print them for `pytest -s`)."""
    text = json.dumps(figures, default=float)
    logger.info("%s: %s", name, text)
    print(f"\n{name}: {text}")


def pose_times(tlog: Path) -> tuple[np.ndarray, np.ndarray]:
    """Vehicle times [s] of the LOCAL_POSITION_NED and ATTITUDE_QUATERNION samples in a .tlog (strictly
    increasing, as the pose track keeps them)."""
    from pymavlink import mavutil

    ts: dict[str, list[float]] = {k: [] for k in POSE_TYPES}
    mlog = mavutil.mavlink_connection(str(tlog), robust_parsing=True)
    while (m := mlog.recv_match(type=list(POSE_TYPES))) is not None:
        tv, s = m.time_boot_ms * 1e-3, ts[m.get_type()]
        if not s or tv > s[-1]:
            s.append(tv)
    return np.array(ts[POSE_TYPES[0]]), np.array(ts[POSE_TYPES[1]])


def no_pose(ts: np.ndarray, t: np.ndarray) -> np.ndarray:
    """True where t [s] is not between two samples ts [s] at most MAX_GAP_S apart (or outside them)."""
    i = np.searchsorted(ts, t, side="right") - 1
    ic = np.clip(i, 0, ts.size - 2)
    return ~((i >= 0) & (t <= ts[-1]) & (ts[ic + 1] - ts[ic] <= MAX_GAP_S))


def check_pose_flags(out: Path, d: Any, rec: dict[str, Any]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Which frames have a pose, by the recorder's rule applied to the telemetry the bench logged: bracketed by
    two samples of each stream at most MAX_GAP_S apart (the twin at SPEEDUP 10 on a loaded machine has gaps of
    its own, besides any cut); frames within EDGE_S of the edge of a gap are left out. Those without are
    flagged LINK_GAP | POS_NONE with zero positions, the others carry no flag. Returns the flagged mask and the
    two streams' sample times [s]."""
    pos_t, att_t = pose_times(out / "bench.tlog")
    expected = {dt: no_pose(pos_t, d.time + dt) | no_pose(att_t, d.time + dt) for dt in (-EDGE_S, 0.0, EDGE_S)}
    clear = (expected[-EDGE_S] == expected[0.0]) & (expected[0.0] == expected[EDGE_S])
    gap = (F.position_quality(d.flags) == F.POS_NONE) & ((d.flags & F.LINK_GAP) != 0)
    assert np.array_equal(gap[clear], expected[0.0][clear])
    assert np.all(d.tx_pos[gap] == 0.0) and np.all(d.rx_pos[gap] == 0.0)  # nothing invented
    assert np.all(d.flags[~gap] == 0)  # RTK fixed, nothing else
    assert rec["no_pose"] == int(gap.sum())
    return gap, pos_t, att_t


def pose_gaps(*streams: np.ndarray) -> list[list[float]]:
    """(start, length) [s] of the gaps longer than MAX_GAP_S in any of the sample streams."""
    out = []
    for ts in streams:
        k = np.flatnonzero(np.diff(ts) > MAX_GAP_S)
        out += [[float(ts[j]), float(ts[j + 1] - ts[j])] for j in k]
    return sorted(out)


# ----- bench sessions against the twin, with relays on its links ----------------------------------------------
@dataclasses.dataclass
class Run:
    """One bench session against the twin: its output, bench.json, the relays and the wall time [s]."""

    out: Path
    session: dict[str, Any]
    mavlink: CuttableRelay
    line: PtyFaultRelay | None
    wall_s: float
    twin_log: list[str]


def bench_against_twin(out: Path, *, watch_factory=None, radar_script=(), radar_seed: int = 0,
                       **cfg: Any) -> Run:
    """The bench session (hil.bench.session.run_session) against a twin process, the MAVLink path through a
    CuttableRelay (watch_factory(relay) -> its watch) and, with radar_script, the radar line through a
    PtyFaultRelay; then the offline processing (image.h5, detections.json, summary.json)."""
    s = load_scenario(SCENARIO)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()
    bench_port = free_udp_port()
    relay = CuttableRelay(bench_port)
    if watch_factory is not None:
        relay.watch = watch_factory(relay)
    twin = line = None
    up_fd = None
    try:
        twin = TwinProcess(str(SCENARIO), speedup=SPEEDUP, seed=s.seed, api_port=relay.port)
        radar_port = twin.radar_path
        if radar_script:
            up_fd = open_raw(twin.radar_path)
            line = PtyFaultRelay(up_fd, out / "ttyRADAR", script=radar_script, seed=radar_seed)
            radar_port = str(line.path)
        # the twin's clock pauses while its virtual radar holds it back: no reboot from a silence alone
        cfg.setdefault("vehicle_clock_runs_in_gaps", False)
        session = run_session(BenchConfig(s, f"udpin:127.0.0.1:{bench_port}", radar_port, out, **cfg),
                              announce=logger.info)
    finally:
        if twin is not None:
            twin.stop()
        relay.close()
        if line is not None:
            line.close()
        if up_fd is not None:
            os.close(up_fd)
    process_scenario_dataset(s, out / "dataset.h5", out)
    return Run(out, session, relay, line, time.monotonic() - t0, twin.lines)


class CutOnVehicleClock:
    """CuttableRelay watch: cut the link `after_s` into the sweep whose end waypoint is mission item `item` and
    restore it `for_s` later, both on the vehicle's clock (time_boot_ms of the pose messages); note the vehicle
    time of the last pose sample forwarded before the cut and of the first after it, per message type."""

    def __init__(self, relay: CuttableRelay, item: int, after_s: float, for_s: float) -> None:
        self.relay, self.item, self.after_s, self.for_s = relay, item, after_s, for_s
        self.tv = -np.inf  # newest vehicle time seen [s]
        self.sweep_t: float | None = None
        self.cut_t: float | None = None
        self.restore_t: float | None = None
        self.wall: list[float] = []  # monotonic times of cut and restore
        self.last_before: dict[str, float] = {}
        self.first_after: dict[str, float] = {}

    def __call__(self, m: Any) -> None:
        t = m.get_type()
        if t in POSE_TYPES:
            self.tv = max(self.tv, m.time_boot_ms * 1e-3)
        elif t == "MISSION_CURRENT" and m.seq == self.item and self.sweep_t is None:
            self.sweep_t = self.tv
        if self.sweep_t is not None and self.cut_t is None and self.tv >= self.sweep_t + self.after_s:
            self.cut_t, self.relay.up = self.tv, False
            self.wall.append(time.monotonic())
        elif self.cut_t is not None and self.restore_t is None and self.tv >= self.cut_t + self.for_s:
            self.restore_t, self.relay.up = self.tv, True
            self.wall.append(time.monotonic())
        if t in POSE_TYPES and self.relay.up:
            tv = m.time_boot_ms * 1e-3
            if self.cut_t is None:
                self.last_before[t] = tv
            elif self.restore_t is not None:
                self.first_after.setdefault(t, tv)


@pytest.fixture(scope="module")
def link_gap_run(tmp_path_factory) -> tuple[Run, CutOnVehicleClock]:
    s = load_scenario(SCENARIO)
    _, _, _, sweeps, _, _, _ = mission_of(s)
    item = next(k for k, (sweep, _d) in sweeps.items() if sweep == 2)  # the middle sweep's end waypoint
    cuts: list[CutOnVehicleClock] = []

    def factory(relay: CuttableRelay) -> CutOnVehicleClock:
        cuts.append(CutOnVehicleClock(relay, item, after_s=2.0, for_s=GAP_S))
        return cuts[0]

    # the bench's 3 s link-loss timeout on the twin's clock: 3 s of vehicle time at SPEEDUP
    run = bench_against_twin(tmp_path_factory.mktemp("gap") / "run", watch_factory=factory,
                             link_loss_timeout_s=3.0 / SPEEDUP)
    c = cuts[0]
    (run.out / "cut.json").write_text(json.dumps({"cut_t": c.cut_t, "restore_t": c.restore_t, "wall": c.wall,
                                                   "last_before": c.last_before, "first_after": c.first_after}))
    return run, cuts[0]


def test_mavlink_gap_flags_the_frames_in_it(link_gap_run):
    run, cut = link_gap_run
    out, b = run.out, run.session
    assert cut.cut_t is not None and cut.restore_t is not None, "the cut never happened"
    assert set(cut.first_after) == set(POSE_TYPES)
    for name in ("dataset.h5", "image.h5", "detections.json", "summary.json", "bench.tlog", "radar.bin",
                 "bench.json", "recording.rrd"):
        assert (out / name).stat().st_size > 0, name
    # the link: lost once during the cut (and maybe more under load), back, the twin flew the whole survey
    link = b["link"]
    kinds = [e["kind"] for e in link["events"]]
    assert link["counters"]["link_losses"] >= 1 and "restored" in kinds and kinds[-1] != "lost"
    assert link["counters"]["reboots"] == link["counters"]["clock_jumps"] == 0
    longest = max(link["gap_s"])
    wall_cut = cut.wall[1] - cut.wall[0]
    assert longest >= wall_cut - 0.1
    # the radar line never noticed
    pc, rec = b["radar_parser"], b["recorder"]
    assert pc["crc_errors"] == pc["seq_gaps"] == pc["bytes_discarded"] == 0
    assert rec["written"] + rec["off_sweep"] + rec["bad_channel"] == rec["frames"]
    d = read_dataset(out / "dataset.h5")
    assert set(np.unique(d.sweep)) == set(range(5))  # no failsafe: every sweep flown and recorded
    gap, pos_t, att_t = check_pose_flags(out, d, rec)
    # the cut: the bench's telemetry has the relay's hole, and every frame acquired in it is written, flagged
    t_lo, t_hi = min(cut.last_before.values()), max(cut.first_after.values())
    for name, ts in zip(POSE_TYPES, (pos_t, att_t)):
        lo, hi = cut.last_before[name], cut.first_after[name]
        assert lo in ts and hi in ts and not np.any((ts > lo) & (ts < hi)), name
    inside = (d.time > t_lo + EDGE_S) & (d.time < t_hi - EDGE_S)
    assert inside.sum() > 0.95 * (t_hi - t_lo) * len(ARRAY.channels) / (ARRAY.cycle_period_us * 1e-6)
    assert np.all(gap[inside]) and np.all(d.sweep[inside] == 2)
    report("mavlink_gap", {
        "gap_vehicle_s": t_hi - t_lo, "cut_vehicle_s": cut.restore_t - cut.cut_t, "cut_wall_s": wall_cut,
        "link_gaps_s": link["gap_s"], "link_losses": link["counters"]["link_losses"],
        "reopens": link["counters"]["reopens"], "frames_flagged": int(gap.sum()), "written": rec["written"],
        "frames": rec["frames"], "frames_flagged_in_cut": int(inside.sum()),
        "frames_flagged_twin_gaps": int(gap.sum() - inside.sum()), "pose_gaps_over_max": pose_gaps(pos_t, att_t),
        "datagrams_dropped": run.mavlink.dropped, "wall_s": run.wall_s,
        "session_wall_s": b["wall_s"]})


# ----- the radar line: client and device ---------------------------------------------------------------------
def test_serial_faults_client_and_device(tmp_path):
    """RadarDevice on a pty master, the relay on its slave, RadarClient on the relay's port (by name)."""
    t0 = time.monotonic()
    master, slave = os.openpty()
    tty.setraw(slave)
    device = RadarDevice(SerialLink(master), speedup=8.0, max_lag_cycles=5.0).start()  # 343 A-scans/s
    script = [(100, "faults", 0.3), (700, "faults", 0.0), (800, "stall", 1.5), (1100, "unplug", 1.0)]
    relay = PtyFaultRelay(slave, tmp_path / "ttyRADAR", script=script, seed=13)
    client = RadarClient(SerialLink(str(relay.path)), ack_timeout=0.5, retries=3, reconnect_interval=0.2)
    got: list[AScanFrame] = []
    try:
        client.configure(ARRAY)
        client.start()
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline and not (relay.script_done.is_set() and relay.ascans > 1500):
            got += list(client.frames(idle_timeout=0.3, duration=0.5))
        client.stop()
        got += list(client.frames(idle_timeout=0.5))
        st = client.status()
    finally:
        client.link.close()
        relay.close()
        device.close()
        os.close(slave)
        os.close(master)
    assert relay.error is None, relay.error
    assert relay.script_done.is_set() and relay.unplugs == 1
    o = relay.oracle()
    pc, cc, lc = client.link.parser.counters, client.counters, client.link.counters
    # every intact frame kept, in order, sample-exact; nothing else
    assert [f.seq for f in got] == o.ascans_intact
    for f in got:
        req = StepRequest(f.cycle, f.step, f.timestamp_us, ARRAY.step_channels(f.step), ARRAY)
        np.testing.assert_array_equal(f.samples, ramp_pattern(req, f.tx, f.rx))
    # every counter as the relay's record implies
    assert (pc.frames_ok, pc.crc_errors, pc.header_crc_errors, pc.seq_gaps, pc.frames_missing, pc.resyncs) == \
        (o.frames_ok, o.crc_errors, o.header_crc_errors, o.seq_gaps, o.frames_missing, o.resyncs)
    assert (pc.bytes_in, pc.bytes_discarded, client.link.parser.pending) == (o.bytes_in, o.bytes_discarded, 0)
    assert pc.truncated == pc.oversize == pc.malformed == pc.seq_repeats == o.seq_repeats == lc.partial_timeouts == 0
    assert set(FAULT_KINDS) <= set(o.faults), o.faults
    # the stall: idle timeouts; the unplug: the port failed, reopened once (after failed tries), stream kept
    assert cc.frame_timeouts >= 1.5 / 0.3 - 1
    assert cc.link_errors >= 1 and cc.reconnects == lc.reopens == 1 and lc.reopen_failures >= 1
    assert cc.restores == 1 and cc.restarts == 0 and cc.restore_failures == 0
    assert device.counters.frames_dropped == 0 and device.counters.frames_sent == relay.ascans
    assert st.frames_sent == relay.ascans and st.rx_errors == 0
    report("serial_faults_client_device", {
        "ascans_sent": relay.ascans, "ascans_kept": len(got), "faults": o.faults, "parser": pc.as_dict(),
        "client": cc.as_dict(), "link": lc.as_dict(), "relay_events": [e for _t, e in relay.events],
        "wall_s": time.monotonic() - t0})


def test_radar_power_cycled_while_unplugged(tmp_path):
    """The adapter goes away and the radar restarts meanwhile (idle, its own default settings, its sequence
    counter from 0): the client reconnects, finds it idle, configures it again and restarts the stream."""
    t0 = time.monotonic()
    master, slave = os.openpty()
    tty.setraw(slave)
    devices = [RadarDevice(SerialLink(master), speedup=8.0, max_lag_cycles=5.0).start()]
    relay = PtyFaultRelay(slave, tmp_path / "ttyRADAR", script=[(120, "unplug", 0.6)], seed=1)
    client = RadarClient(SerialLink(str(relay.path)), ack_timeout=0.5, retries=3, reconnect_interval=0.2)
    got: list[AScanFrame] = []
    try:
        client.configure(ARRAY)
        client.start()
        deadline = time.monotonic() + 30.0
        while time.monotonic() < deadline and not (relay.script_done.is_set() and len(got) > 400):
            got += list(client.frames(idle_timeout=0.3, duration=0.1))
            if relay.state == "down" and len(devices) == 1:  # the radar power-cycles while unplugged
                devices[0].close()
                devices.append(RadarDevice(SerialLink(master), speedup=8.0, max_lag_cycles=5.0).start())
        client.stop()
        got += list(client.frames(idle_timeout=0.5))
        st = client.status()
    finally:
        client.link.close()
        relay.close()
        for dev in devices:
            dev.close()
        os.close(slave)
        os.close(master)
    assert relay.error is None and len(devices) == 2
    o = relay.oracle()
    pc, cc = client.link.parser.counters, client.counters
    assert [f.seq for f in got] == o.ascans_intact
    assert (pc.seq_gaps, pc.frames_missing, pc.seq_repeats, pc.crc_errors) == \
        (o.seq_gaps, o.frames_missing, o.seq_repeats, 0) and o.seq_repeats == 1
    assert cc.reconnects == cc.restores == cc.restarts == 1 and cc.naks == 0
    k = next(i for i in range(1, len(got)) if got[i].seq < got[i - 1].seq)  # the new radar's counter from 0
    after = got[k:]
    assert after and after[0].cycle == 0 and after[0].step == 0
    assert st.settings == ARRAY and devices[1].counters.frames_sent == len(after) > 200
    report("radar_power_cycled", {"frames": len(got), "after_restart": len(after), "client": cc.as_dict(),
                                  "parser": pc.as_dict(), "wall_s": time.monotonic() - t0})


def test_reconnect_by_hand_after_a_link_error(tmp_path):
    """Reconnecting off: the unplugged port raises LinkError out of frames(); reconnect() brings it back."""
    master, slave = os.openpty()
    tty.setraw(slave)
    device = RadarDevice(SerialLink(master), speedup=8.0, max_lag_cycles=5.0).start()
    relay = PtyFaultRelay(slave, tmp_path / "ttyRADAR", script=[(60, "unplug", 0.5)])
    client = RadarClient(SerialLink(str(relay.path)), ack_timeout=0.5, retries=3)
    got: list[AScanFrame] = []
    try:
        client.configure(ARRAY)
        client.start()
        with pytest.raises(LinkError):
            deadline = time.monotonic() + 10.0
            while time.monotonic() < deadline:
                got += list(client.frames(idle_timeout=0.3, duration=0.2))
        n_before = len(got)
        t0 = time.monotonic()
        assert client.reconnect(10.0)
        reconnect_s = time.monotonic() - t0
        got += list(client.frames(max_frames=100, idle_timeout=1.0))
        client.stop()
    finally:
        client.link.close()
        relay.close()
        device.close()
        os.close(slave)
        os.close(master)
    assert relay.error is None and len(got) == n_before + 100
    assert [f.seq for f in got] == relay.oracle().ascans_intact[:len(got)]
    cc = client.counters
    assert (cc.reconnects, cc.restores, cc.restarts, cc.link_errors) == (1, 1, 0, 0)
    assert 0.3 < reconnect_s < 3.0  # the port was away for 0.5 s
    report("reconnect_by_hand", {"reconnect_s": reconnect_s, "link": client.link.counters.as_dict()})


# ----- the radar line during a session -----------------------------------------------------------------------
@pytest.fixture(scope="module")
def serial_fault_run(tmp_path_factory) -> Run:
    # ~43 A-scans per simulated second: faults in sweeps 0-1, then a 1.2 s stall, then the adapter unplugged
    # for 0.5 s (each wall second is 10 s of flight at SPEEDUP 10)
    script = [(700, "faults", 0.05), (1700, "faults", 0.0), (2000, "stall", 1.2), (2900, "unplug", 0.5)]
    return bench_against_twin(tmp_path_factory.mktemp("serial") / "run", radar_script=script, radar_seed=5)


def test_serial_faults_during_a_session(serial_fault_run):
    run = serial_fault_run
    out, b, line = run.out, run.session, run.line
    assert line is not None and line.error is None, line.error
    assert line.script_done.is_set() and line.unplugs == 1
    o = line.oracle()
    pc, cc, lc, rec = b["radar_parser"], b["radar_client"], b["radar_link"], b["recorder"]
    assert (pc["frames_ok"], pc["crc_errors"], pc["header_crc_errors"], pc["seq_gaps"], pc["frames_missing"],
            pc["resyncs"], pc["bytes_discarded"]) == (o.frames_ok, o.crc_errors, o.header_crc_errors, o.seq_gaps,
                                                       o.frames_missing, o.resyncs, o.bytes_discarded)
    assert pc["truncated"] == pc["malformed"] == lc["partial_timeouts"] == 0
    assert cc["frames_received"] == rec["frames"] == len(o.ascans_intact)
    assert cc["reconnects"] == lc["reopens"] == 1 and cc["link_errors"] >= 1 and cc["frame_timeouts"] >= 1
    assert cc["restores"] == 1 and cc["restarts"] == 0
    # radar.bin holds every intact A-scan, none else
    p = StreamParser()
    seqs = [m.seq for m in p.feed((out / "radar.bin").read_bytes()) if isinstance(m, AScanFrame)]
    assert seqs == o.ascans_intact and p.counters.bytes_discarded == 0
    # the dataset: every sweep, the frames written as the telemetry allows (the MAVLink side was not cut)
    assert rec["written"] + rec["off_sweep"] + rec["bad_channel"] == rec["frames"]
    d = read_dataset(out / "dataset.h5")
    assert d.n_scans == rec["written"] and set(np.unique(d.sweep)) == set(range(5))
    gap, pos_t, att_t = check_pose_flags(out, d, rec)  # only the twin's own telemetry gaps, if any
    for name in ("image.h5", "detections.json", "summary.json", "bench.tlog", "recording.rrd"):
        assert (out / name).stat().st_size > 0, name
    report("serial_faults_session", {
        "ascans_from_radar": line.ascans, "ascans_kept": len(o.ascans_intact), "faults": o.faults,
        "parser": pc, "client": cc, "link": lc, "written": rec["written"], "no_pose": rec["no_pose"],
        "pose_gaps_over_max": pose_gaps(pos_t, att_t), "wall_s": run.wall_s,
        "session_wall_s": b["wall_s"], "relay_events": [e for _t, e in line.events]})


# ----- the bench killed ---------------------------------------------------------------------------------------
def _children(pid: int) -> list[int]:
    """Process ids whose parent is `pid` (from /proc)."""
    kids = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                kids.append(int(entry.name))
    return kids


def _alive(pid: int, marker: str) -> bool:
    """True while process `pid` runs and its command line holds `marker` (not a zombie, not a reused pid)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        return state != "Z" and marker in Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace")
    except OSError:
        return False


def _wait_gone(pid: int, marker: str, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if not _alive(pid, marker):
            return True
        time.sleep(0.1)
    return not _alive(pid, marker)


@pytest.fixture(scope="module")
def killed_run(tmp_path_factory) -> dict[str, Any]:
    """`python -m hil.bench twin` killed with SIGKILL once the dataset holds 300 complete rows."""
    out = tmp_path_factory.mktemp("kill") / "run"
    log = out.parent / "bench.log"
    t0 = time.monotonic()
    with open(log, "w") as lf:
        proc = subprocess.Popen([sys.executable, "-m", "hil.bench", "twin", "--scenario", str(SCENARIO),
                                 "--speedup", str(SPEEDUP), "--out", str(out)], cwd=ROOT, stdout=lf,
                                stderr=subprocess.STDOUT, env={**os.environ, "PYTHONPATH": str(ROOT)})
    twin_pid = None
    seen: list[int] = []  # complete rows after each poll that found new ones
    try:
        reader = DatasetReader(out / "dataset.h5")
        deadline = time.monotonic() + 180.0
        while not seen or seen[-1] < 300:
            assert proc.poll() is None, f"the bench exited early ({proc.returncode}): {log.read_text()[-3000:]}"
            assert time.monotonic() < deadline, "the dataset did not grow to 300 rows in 180 s"
            if twin_pid is None:
                twin_pid = next((k for k in _children(proc.pid) if _alive(k, "hil.twin")), None)
            try:
                rec = reader.poll()
            except (OSError, ValueError):  # not there yet, or its layout not yet complete
                rec = None
            if rec is not None:
                seen.append(reader.next_row)
            time.sleep(0.05)
        t_kill_wall, t_kill = time.time(), time.monotonic()
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10.0)
        twin_exited = twin_pid is not None and _wait_gone(twin_pid, "hil.twin", 5.0)
        twin_exit_s = time.monotonic() - t_kill if twin_exited else None
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10.0)
        orphan = twin_pid is not None and _alive(twin_pid, "hil.twin")
        if orphan:  # the twin outlived its parent: end it (we started it, through the bench)
            os.kill(twin_pid, signal.SIGTERM)
            if not _wait_gone(twin_pid, "hil.twin", 15.0):
                os.kill(twin_pid, signal.SIGKILL)
                _wait_gone(twin_pid, "hil.twin", 5.0)
    return {"out": out, "seen": seen, "t_kill_wall": t_kill_wall, "twin_pid": twin_pid, "twin_exited": twin_exited,
            "twin_exit_s": twin_exit_s, "orphan_cleaned": orphan, "wall_s": time.monotonic() - t0,
            "to_kill_s": t_kill - t0}


def test_killed_bench_leaves_readable_recordings(killed_run):
    k = killed_run
    out, seen = k["out"], k["seen"]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        d = read_dataset(out / "dataset.h5")
    beyond = [w for w in caught if issubclass(w.category, IncompleteDatasetWarning)]
    assert d.n_scans >= seen[-1]  # every chunk seen complete before the kill is there
    largest = int(np.max(np.diff([0] + seen)))
    assert d.n_scans - seen[-1] <= 3 * largest  # at most what was appended between the last poll and the kill
    assert np.all(np.isfinite(d.samples)) and np.all(np.isfinite(d.tx_pos)) and np.all(np.diff(d.time) > -1.0)
    # RTK fixed throughout; the only scans without a position are flagged telemetry gaps (under load the twin's
    # own telemetry has gaps longer than the recorder bridges)
    q = F.position_quality(d.flags)
    assert np.all((q == F.POS_RTK_FIXED) | ((q == F.POS_NONE) & ((d.flags & F.LINK_GAP) != 0)))
    assert np.mean(q == F.POS_RTK_FIXED) > 0.8
    # bench.tlog: every message up to about a second before the kill
    from pymavlink import mavutil

    mlog = mavutil.mavlink_connection(str(out / "bench.tlog"), robust_parsing=True)
    n_msgs, last_t = 0, 0.0
    while (m := mlog.recv_match()) is not None:
        if m.get_type() != "BAD_DATA":
            n_msgs, last_t = n_msgs + 1, m._timestamp
    assert n_msgs > 500 and last_t > k["t_kill_wall"] - 2.5
    # radar.bin: intact frames, no gap, at most the frame being written cut off at the end
    p = StreamParser()
    frames = [m for m in p.feed((out / "radar.bin").read_bytes()) if isinstance(m, AScanFrame)]
    pc = p.counters
    assert len(frames) > 300 and pc.crc_errors == pc.header_crc_errors == pc.seq_gaps == 0
    assert pc.bytes_discarded == 0 and p.pending < 24 + 48 + 2 * ARRAY.n_samples
    report("bench_killed", {
        "rows_seen_before_kill": seen[-1], "rows_read": d.n_scans, "rows_beyond_complete": len(beyond),
        "polls": len(seen), "largest_step_rows": largest, "tlog_messages": n_msgs,
        "tlog_last_before_kill_s": k["t_kill_wall"] - last_t, "radar_bin_frames": len(frames),
        "radar_bin_tail_bytes": p.pending, "to_kill_s": k["to_kill_s"], "wall_s": k["wall_s"],
        "twin_exited_after_s": k["twin_exit_s"], "orphan_cleaned": k["orphan_cleaned"]})


def test_twin_does_not_outlive_the_killed_bench(killed_run):
    assert killed_run["twin_pid"] is not None, "the twin child was not found"
    assert killed_run["twin_exited"], "the twin was still running 5 s after its parent was killed"
