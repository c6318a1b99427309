"""`make hil-twin` end to end: the bench flies regress-small through the twin vehicle (UDP) while recording the
twin's virtual radar (pty) at SPEEDUP 10, geo-references live, images sweep by sweep, processes and scores;
then `make replay` rebuilds the same dataset from what the links carried."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gprsar.io import flags as F
from gprsar.io.dataset import read_dataset
from hil.bench.replay import replay_dataset
from hil.bench.twin_session import run_twin_session, same_slice_pscr
from scenarios.schema import load_scenario

pytestmark = pytest.mark.timeout(600)


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    out = tmp_path_factory.mktemp("hil") / "run"
    s = load_scenario("scenarios/regress-small.toml")
    lines: list[str] = []
    report = run_twin_session(s, "regress-small", out, speedup=10.0, announce=lines.append)
    return s, out, report, lines


def test_products_and_counters(session):
    s, out, report, lines = session
    for name in ("dataset.h5", "image.h5", "detections.json", "summary.json", "report.json", "report.md",
                 "recording.rrd", "bench.tlog", "radar.bin", "radar_arrivals.txt", "bench.json", "twin.log",
                 "commands.jsonl", "offline-same-flight/dataset.h5"):
        assert (out / name).stat().st_size > 0, name
    rad = report["radar"]
    assert rad["parser"]["crc_errors"] == 0 and rad["parser"]["seq_gaps"] == 0 and rad["parser"]["resyncs"] == 0
    assert rad["written"] > 7000 and rad["no_pose"] == 0 and rad["rtk_not_fixed"] == 0
    assert rad["written"] + rad["off_sweep"] == rad["frames"]
    # the clock map recovered the virtual radar's clock (offset 1000 s, +40 ppm: vehicle = (radar - 1000) / (1 + 40e-6))
    cm = report["clock_map"]
    assert cm["source"] == "trigger" and cm["drift"] == pytest.approx(1 / (1 + 40e-6) - 1, abs=1e-7)
    ge = report["georeference_error"]
    assert ge["scans"] == rad["written"] and max(ge["rms_m"]) < 0.02
    d = read_dataset(out / "dataset.h5")
    assert set(np.unique(d.sweep)) == set(range(15)) and np.all(F.position_quality(d.flags) == F.POS_RTK_FIXED)
    assert report["live"]["sweeps_imaged"] == 15 and any("detection at" in x for x in lines)
    print(json.dumps({"targets": [(t["id"], t["pscr_db"]["psm"], t["true_positions_pscr_db"],
                                   t["same_flight_pscr_db"]) for t in report["targets"]],
                      "detection": report["detection"], "georeference_rms_mm": [v * 1e3 for v in ge["rms_m"]]}))


def test_targets_imaged_near_the_perfect_positions_image(session):
    s, out, report, _ = session
    pscr = {t["id"]: t["pscr_db"]["psm"] for t in report["targets"]}
    assert all(np.isfinite(v) for v in pscr.values())
    assert report["detection"]["pd"] >= 0.5
    assert pscr["a"] > 10.0 and pscr["b"] > 10.0  # the AT mine and the cans stand out as they do offline
    # the same flight and samples imaged with the twin's true antenna positions: what the bench's
    # geo-referencing (clock map, the autopilot's pose estimate, lever arms) costs. Its error (6 / 7 / 10 mm rms)
    # is the offline runner's RTK-based one (6 / 7 / 12 mm); on the 4-5 cm deep small targets that costs up to
    # 2.3 dB in the runs measured, 0.7 dB on average
    # compared on the bench's slice of each target (see the next test for why)
    one = same_slice_pscr(s, out / "image.h5", out / "true-positions" / "image.h5")
    diff = [v["bench_db"] - v["other_db"] for v in one.values()]
    assert all(abs(d) <= 3.0 for d in diff) and abs(float(np.mean(diff))) <= 1.5, one


def test_bench_image_matches_the_offline_chain_on_the_same_flight(session):
    """The twin's command log flown again offline and imaged by the offline chain (hil.bench.same_flight), its
    radar firing on the twin radar's trigger events: the bench adds only int16 counts over the pty, the clock
    map, 10 Hz telemetry and other noise draws. Compared on the slice where the bench's image of each target
    peaks (PSCR picks its slice by the peak: target c, a 12 cm plastic disk 5 cm deep, echoes alike from its
    top and bottom faces, and the pick flips between images to a slice 8-10 cm away whose clutter is 4-10 times
    higher: 5.6 vs 16.7 dB for c, 17.7 vs 24.7 dB for the AT mine a). Measured on two recorded sessions:
    |difference| <= 0.26 dB per target. With the offline radar on its own trigger phase instead, the same two
    sessions gave up to 1.96 dB (target d, the wooden plate): the phase alone moves d by 1.4-2.2 dB over four
    phases of one flight, the noise draw < 0.03 dB."""
    _, _, report, _ = session
    one_slice = {t["id"]: t["delta_same_slice_db"] for t in report["targets"]}
    assert all(d is not None and abs(d) <= 1.0 for d in one_slice.values()), one_slice
    assert report["same_flight"]["same_slice_abs_delta_db_mean"] <= 0.5, one_slice
    assert report["same_flight"]["trigger_events"] == "twin radar"
    assert report["detection"]["pd"] >= 0.75 and report["same_flight"]["pd"] >= 0.75


def test_replay_gives_the_recorded_dataset(session, tmp_path):
    s, out, _, _ = session
    counts = replay_dataset(s, out, tmp_path / "replay.h5")
    a, b = read_dataset(out / "dataset.h5"), read_dataset(tmp_path / "replay.h5")
    assert counts["recorder"]["written"] == a.n_scans == b.n_scans
    assert np.array_equal(a.channel, b.channel) and np.array_equal(a.samples, b.samples)
    assert np.abs(a.tx_pos - b.tx_pos).max() < 1e-6 and np.abs(a.time - b.time).max() < 1e-6


def test_replay_without_the_trigger_wire_maps_the_clock_by_arrivals(session, tmp_path):
    """The same recording replayed with the radar clock mapped from the frames' arrival times (as a bench without
    the trigger wire does, radar_arrivals.txt): every frame placed, the map late by the radar's smallest latency.
    The twin's virtual radar synthesises a cycle before it sends its first frame (~30-70 ms wall), and SPEEDUP 10
    makes that 0.3-0.7 s of vehicle time (measured: 0.51-0.72 s late under load, drifting by up to 0.15 s over
    the flight): usable for a coarse map, not for
    imaging, which is why the bench wants the trigger wire (hil/README.md)."""
    s, out, report, _ = session
    counts = replay_dataset(s, out, tmp_path / "arrival.h5", clock_source="arrival")
    rc = counts["recorder"]
    assert rc["frames"] == rc["written"] + rc["off_sweep"] and abs(rc["written"] - report["radar"]["written"]) <= 48
    arr, trig = counts["clock_maps"]["0"], report["clock_map"]
    assert arr["source"] == "arrival" and trig["source"] == "trigger"
    d = read_dataset(out / "dataset.h5")
    r = (d.time - trig["offset"]) / (1 + trig["drift"])  # the frames' radar timestamps
    dt = (arr["offset"] + (1 + arr["drift"]) * r) - d.time
    print(json.dumps({"arrival_minus_trigger_ms": {"median": float(np.median(dt) * 1e3),
                                                   "max_abs": float(np.abs(dt).max() * 1e3)}}))
    assert 0.0 < np.median(dt) < 1.0 and np.ptp(dt) < 0.3  # late (never early), by < 100 ms wall, drifting
