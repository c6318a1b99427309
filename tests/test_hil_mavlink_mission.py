"""Mission upload / download / verify against the fake vehicle on loopback, with protocol faults."""

import time

import pytest

from hil_fake_vehicle import Bench, waypoints
from hil.mavlink.connection import MAV
from hil.mavlink.mission_upload import (MissionClient, MissionMismatchError, MissionTransferError,
                                        compare_missions, item_dict)


def test_upload_200_and_verify():
    items = waypoints(200)
    with Bench() as b:
        mc = MissionClient(b.link, item_timeout=0.5)
        t0 = time.monotonic()
        dt = mc.upload_and_verify(items)
        print(f"200-item upload {dt:.3f} s, upload+download {time.monotonic() - t0:.3f} s")
        assert len(b.vehicle.mission) == 200 and dt < 10


def test_faults_dropped_item_duplicates_legacy_requests():
    items = waypoints(20)
    with Bench(vehicle_kw={}) as b:
        b.vehicle.drop_items = {0, 7}
        b.vehicle.duplicate_requests = True
        b.vehicle.legacy_requests = True  # MISSION_REQUEST (non-INT): answered with MISSION_ITEM_INT
        MissionClient(b.link, item_timeout=0.4).upload_and_verify(items)
        assert {m.get_type() for m in b.vehicle.received} >= {"MISSION_ITEM_INT"}
        assert "MISSION_ITEM" not in {m.get_type() for m in b.vehicle.received}


def test_silent_vehicle_timeout_names_item():
    with Bench() as b:
        b.vehicle.mission_mute = True
        with pytest.raises(MissionTransferError) as e:
            MissionClient(b.link, item_timeout=0.15, retries=2).upload(waypoints(5))
        assert e.value.seq == 0 and "timeout" in str(e.value) and "2 retries" in str(e.value)


def test_ack_error_named():
    with Bench() as b:
        b.vehicle.ack_error = MAV.MAV_MISSION_NO_SPACE
        with pytest.raises(MissionTransferError) as e:
            MissionClient(b.link, item_timeout=0.4).upload(waypoints(4))
        assert e.value.ack_type == MAV.MAV_MISSION_NO_SPACE and "MAV_MISSION_NO_SPACE" in str(e.value)
        assert e.value.seq == 3


def test_readback_mismatch_diff():
    items = waypoints(6)
    with Bench() as b:
        b.vehicle.corrupt_readback = {4: {"z": 12.5}}
        with pytest.raises(MissionMismatchError) as e:
            MissionClient(b.link, item_timeout=0.4).upload_and_verify(items)
        assert e.value.diffs == [(4, "z", 10.0, 12.5)] and "item 4: z" in str(e.value)


def test_clear_and_set_current():
    with Bench() as b:
        mc = MissionClient(b.link, item_timeout=0.4)
        mc.upload(waypoints(3))
        mc.set_current(2)
        assert b.vehicle.current == 2
        mc.clear_all()
        assert mc.download() == []


def test_compare_and_item_dict():
    a = waypoints(2)
    msg = MAV.MAVLink_mission_item_int_message(1, 1, **{k: v for k, v in a[1].items()}, mission_type=0)
    assert compare_missions(a, [a[0], msg]) == []
    assert compare_missions(a, a[:1]) == [(None, "count", 2, 1)]
    with pytest.raises(ValueError):
        item_dict({"seq": 0})
