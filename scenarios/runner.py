"""One end-to-end run: plan -> fly -> trigger -> synthesize -> record -> process -> detect -> score -> report.

`run_scenario` is what `make scenario NAME=landmines` and `gprtwin scenario` call. The processing half is the
same call a user makes on any recording (`gprsar.process_dataset.process_dataset` on `dataset.h5`), so a
simulated run is scored exactly like a bench or field recording. Every number in the report comes from the
files this run wrote.
"""

from __future__ import annotations

import dataclasses
import json
import platform
import subprocess
from dataclasses import asdict
from importlib import metadata
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
from rich.console import Console

from gprsar.io import flags as F
from gprsar.io.dataset import DatasetWriter
from gprsar.io.export import export_run
from gprsar.io.image import read_image
from gprsar.io.json_values import json_safe
from gprsar.radar.array_presets import ArrayGeometry, array_preset
from scenarios import component_configs as cc
from scenarios.model import Scenario
from scenarios.run_outputs import RunDir, StageTimer, print_summary_table
from sim.plan.survey_plan import SurveyPlan

RECORD_CHUNK = 8192  # A-scans appended to dataset.h5 per chunk (each chunk survives a kill)


def _versions() -> dict[str, str]:
    """Versions of the code (package + git commit when available) and the key libraries."""
    out = {"python": platform.python_version()}
    for dist, key in (("gprsar-twin", "gprsar_twin"), ("numpy", "numpy"), ("scipy", "scipy"),
                      ("mujoco", "mujoco"), ("numba", "numba"), ("h5py", "h5py"), ("rerun-sdk", "rerun_sdk")):
        try:
            out[key] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[key] = "not installed"
    try:
        rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, timeout=5,
                             cwd=Path(__file__).resolve().parent)
        if rev.returncode == 0 and rev.stdout.strip():
            out["git_commit"] = rev.stdout.strip()
    except (OSError, subprocess.SubprocessError):
        pass
    return out


def survey_plan(s: Scenario, geometry: ArrayGeometry, mass_kg: float) -> SurveyPlan:
    """The plan to fly: `flight.plan_file` (a ground-station .plan, moved into the scenario's ENU) or the scheme."""
    from gprsar.geodesy import GeoPoint, wgs84_to_enu
    from sim.plan.qgc_plan import read_qgc_plan
    from sim.plan.sweep_patterns import plan_survey

    f = s.flight
    if f.plan_file is None:
        return plan_survey(s.area.bounds, f.scheme, geometry, f.height_agl, f.speed, margin_along=f.margin_along,
                           margin_across=f.margin_across, turn_radius=f.turn_radius,
                           battery=cc.battery_spec(s, mass_kg), f_max=s.radar.f_max,
                           flight_model=flight_time_model(s), layout=f.sweep_layout)
    path = Path(f.plan_file)
    if not path.is_absolute() and s.source_path is not None:
        path = Path(s.source_path).parent / path
    if not path.is_file():
        raise FileNotFoundError(2, "flight.plan_file not found", str(path))
    plan, home = read_qgc_plan(path)
    here = GeoPoint(f.home_lat, f.home_lon, f.home_alt)
    de, dn, _ = wgs84_to_enu(np.array([home.lat_deg, home.lon_deg, home.alt_m]), here)
    sweeps = tuple(dataclasses.replace(sw, x=sw.x + de, y_start=sw.y_start + dn, y_end=sw.y_end + dn)
                   for sw in plan.sweeps)
    x0, x1, y0, y1 = plan.area
    return dataclasses.replace(plan, sweeps=sweeps, area=(x0 + de, x1 + de, y0 + dn, y1 + dn))


def flight_time_model(s: Scenario):
    """The FlightTimeModel of the scenario's [flight] (the motion limits the twin flies)."""
    from sim.plan.flight_time import FlightTimeModel

    return FlightTimeModel(heading=s.flight.heading, accel_max=s.flight.accel_max)


def dataset_header(s: Scenario, geometry: ArrayGeometry, scheme: str, creator: str) -> dict[str, Any]:
    """DatasetWriter keyword arguments of a scenario's dataset: the array tables, the radar sampling, attributes."""
    r = s.radar
    from gprsar.geodesy import GeoPoint, GeoReference

    attrs = {"scenario": s.name, "seed": s.seed, "scheme": scheme, "area": list(s.area.bounds), "creator": creator,
             "array": geometry.name,
             **GeoReference(GeoPoint(s.flight.home_lat, s.flight.home_lon, s.flight.home_alt)).to_attrs()}
    return dict(channels=geometry.channels, tx_offset_body=geometry.tx_offset_body,
                rx_offset_body=geometry.rx_offset_body, dt=r.dt, t0=r.t0, f_min=r.f_min, f_max=r.f_max,
                n_samples=r.n_samples, attrs=attrs)


def fly_and_record(s: Scenario, run: RunDir, timer: StageTimer) -> dict[str, Any]:
    """Plan, fly, trigger, synthesise and record `dataset.h5`; returns the flight-side objects for the report."""
    from sim.flight.airframe import Airframe
    from sim.flight.realism import flight_realism
    from sim.flight.simulate import fly_survey

    geometry = array_preset(s.radar.array)
    with timer.stage("plan"):
        plan = survey_plan(s, geometry, Airframe().mass)
    with timer.stage("fly") as progress:
        log = fly_survey(plan, terrain=s.scene.terrain, wind=cc.wind_config(s), rtk=cc.rtk_config(s),
                         rangefinder=cc.rangefinder_config(s), imu=cc.imu_config(s), geometry=geometry, seed=s.seed,
                         heading=s.flight.heading, accel_max=s.flight.accel_max, progress=progress)
        realism = flight_realism(log)
    tl = record_flight(s, log, run.dataset_h5, plan.scheme, timer)
    return {"plan": plan, "log": log, "timeline": tl, "realism": realism, "geometry": geometry}


def record_flight(s: Scenario, log: Any, dataset: Path, scheme: str, timer: StageTimer,
                  creator: str = "gprsar-twin simulator", noise_stream: int = 0,
                  trigger_events: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None) -> Any:
    """Radar trigger timeline along a flown FlightLog, forward model, `dataset` written; the TriggerTimeline
    (noise_stream: another draw of the thermal noise on the same ground, gprsar.forward.synthesize;
    trigger_events: a radar's own (t, step, cycle), sim.trigger.radar_trigger.radar_timeline)."""
    from gprsar.forward.realisation_area import realisation_area
    from gprsar.forward.synthesize import synthesize
    from sim.trigger.radar_trigger import radar_timeline

    geometry = array_preset(s.radar.array)
    with timer.stage("trigger"):
        tl = radar_timeline(log, geometry, s.seed, georef=s.sensors.georef, events=trigger_events)
    if tl.n == 0:
        raise RuntimeError("the flight recorded no radar trigger on any sweep")
    writer_kw = dataset_header(s, geometry, scheme, creator)
    r = s.radar
    if s.tiling is not None:  # a large field: synthesised and recorded a block of sweeps at a time
        with timer.stage("synthesize+record") as progress:
            _record_by_sweep_blocks(s, geometry, tl, log, dataset, writer_kw, progress)
        return tl
    with timer.stage("synthesize+record") as progress:
        # one call for the whole flight: the rough surface, the stones and the noise level are one realisation,
        # the ground over the scenario's realisation area (the twin's virtual radar realises the same one)
        res = synthesize(s.scene, r, geometry, tl.tx_pos_true, tl.rx_pos_true, tl.channel, tl.q_body_to_enu,
                         seed=s.seed, area=realisation_area(s.area.bounds), progress=progress,
                         noise_stream=noise_stream)
        if res.raw_samples is not None:
            writer_kw.update(raw_n_samples=res.raw_samples.shape[1], raw_dt=res.raw_dt, mseq_code=res.mseq_code)
        with DatasetWriter(dataset, **writer_kw) as writer:
            writer.write_truth(
                tx_pos=tl.tx_pos_true, rx_pos=tl.rx_pos_true, targets=s.scene.targets, scene=s.scene,
                flight={"t": log.t, "pos_enu": log.pos_enu, "q_body_to_enu": log.q_body_to_enu,
                        "vel_enu": log.vel_enu, "measured_t": log.rtk_t_meas, "measured_pos_enu": log.rtk_pos_enu})
            for a in range(0, tl.n, RECORD_CHUNK):
                sl = slice(a, min(a + RECORD_CHUNK, tl.n))
                extra = {"raw_samples": res.raw_samples[sl]} if res.raw_samples is not None else {}
                writer.append(res.samples[sl], tl.t[sl], tl.channel[sl], tl.tx_pos[sl], tl.rx_pos[sl], tl.flags[sl],
                              attitude=tl.q_body_to_enu_est[sl], height_agl=tl.height_agl[sl], sweep=tl.sweep[sl],
                              direction=tl.direction[sl], **extra)
    return tl


def _record_by_sweep_blocks(s: Scenario, geometry: ArrayGeometry, tl, log, dataset: Path, writer_kw: dict[str, Any],
                            progress) -> None:
    """dataset.h5 of a tiled scenario: the truth, then each block of sweeps synthesised and appended."""
    from scenarios.field_run import synthesized_blocks

    writer = None
    try:
        for rows, res in synthesized_blocks(s, geometry, tl):
            if writer is None:
                if res.raw_samples is not None:
                    writer_kw.update(raw_n_samples=res.raw_samples.shape[1], raw_dt=res.raw_dt, mseq_code=res.mseq_code)
                writer = DatasetWriter(dataset, **writer_kw)
                writer.write_truth(
                    tx_pos=tl.tx_pos_true, rx_pos=tl.rx_pos_true, targets=s.scene.targets, scene=s.scene,
                    flight={"t": log.t, "pos_enu": log.pos_enu, "q_body_to_enu": log.q_body_to_enu,
                            "vel_enu": log.vel_enu, "measured_t": log.rtk_t_meas, "measured_pos_enu": log.rtk_pos_enu})
            extra = {"raw_samples": res.raw_samples} if res.raw_samples is not None else {}
            writer.append(res.samples, tl.t[rows], tl.channel[rows], tl.tx_pos[rows], tl.rx_pos[rows], tl.flags[rows],
                          attitude=tl.q_body_to_enu_est[rows], height_agl=tl.height_agl[rows], sweep=tl.sweep[rows],
                          direction=tl.direction[rows], **extra)
            if progress is not None:
                progress(int(rows[-1]) + 1, tl.n)
    finally:
        if writer is not None:
            writer.close()


def coverage_of_dataset(s: Scenario, dataset: Path) -> tuple[dict[str, Any], np.ndarray, tuple[float, float]]:
    """Samples-per-cell statistics of the flown CMPs on sampling-criterion cells (seed 001 eq. 3)."""
    from sim.coverage import cell_sizes, coverage_stats, dataset_positions, samples_per_cell_map

    cell_along, cell_across = cell_sizes("criterion", f_max=s.radar.f_max, height=s.flight.height_agl,
                                         mask_along=s.processing.mask_along, mask_across=s.processing.mask_across)
    pos, sweep_ids, _ = dataset_positions(dataset)
    stats = coverage_stats(pos, s.area.bounds, cell_along, cell_across, sweep_ids)
    counts = samples_per_cell_map(pos, s.area.bounds, cell_along, cell_across)
    return stats, counts, (cell_along, cell_across)


def target_rows(s: Scenario, metrics: dict[str, Any] | None) -> list[dict[str, Any]]:
    """Per-target rows of report.json from the chain's metrics (targets in truth order, PSCR keyed by id)."""
    rows = []
    pscr = (metrics or {}).get("pscr_db", {})
    match = (metrics or {}).get("match", {})
    for k, t in enumerate(s.scene.targets):
        p = {"psm": json_safe(pscr["psm"].get(t.id)) if "psm" in pscr else None}
        if "masked-sar" in pscr:
            p["masked_sar"] = json_safe(pscr["masked-sar"].get(t.id))
        detected = bool(match["matched"][k]) if "matched" in match else False
        err = match["position_error_m"][k] if "position_error_m" in match else None
        rows.append({"id": t.id, "label": t.label, "depth_m": t.depth, "material": t.material,
                     "pscr_db": p, "detected": detected, "position_error_m": json_safe(err)})
    return rows


def process_scenario_dataset(s: Scenario, dataset: Path, out: Path, *, method: str | None = None) -> dict[str, Any]:
    """`process_dataset` on a scenario's dataset with its [processing] and [scoring] settings; the summary dict."""
    if s.tiling is not None:  # a large field: tiles on Dask (scenarios/field_run.py)
        from scenarios.field_run import process_field

        return process_field(dataset, out, cc.chain_config(s, method=method), s.tiling, cc.detection_config(s),
                             cc.scoring_config(s))
    from gprsar.process_dataset import process_dataset

    return process_dataset(dataset, out, chain=cc.chain_config(s, method=method), detection=cc.detection_config(s),
                           scoring=cc.scoring_config(s))


def run_scenario(s: Scenario, out: str | Path, *, method: str | None = None, show: bool = True,
                 artifacts: bool = True) -> dict[str, Any]:
    """Run scenario `s` end to end into directory `out`; returns the report dict (also written as files).

    `artifacts` False skips the figures and recording.rrd (report.json and report.md are still written): what
    campaign cases do, where that stage is the largest.
    """
    out = Path(out)
    run = RunDir(out.name, root=out.parent)
    timer = StageTimer(show=show)
    artifacts = artifacts and s.tiling is None  # the figures and recording read the whole dataset and image
    flown = fly_and_record(s, run, timer)
    with timer.stage("process+detect+score"):
        summary = process_scenario_dataset(s, run.dataset_h5, run.path, method=method)
        export_run(run.path, ("geojson",))  # detections.geojson: the detections on a map
    with timer.stage("coverage"):
        cov, counts, cells = coverage_of_dataset(s, run.dataset_h5)
    realism, plan, log, tl = flown["realism"], flown["plan"], flown["log"], flown["timeline"]
    log.save(run.path / "flight_log.npz")  # truth and measured trajectory at the log rate
    np.savez_compressed(run.path / "trigger_timeline.npz", **{k: getattr(tl, k) for k in tl.__dataclass_fields__})
    metrics = summary.get("metrics", {})
    match = metrics.get("match", {})
    report: dict[str, Any] = {
        "scenario": s.name,
        "scheme": plan.scheme,
        "seed": s.seed,
        "wind": {"mean_speed_m_s": s.wind.mean_speed, "direction_deg": s.wind.direction_deg,
                 "turbulence": s.wind.turbulence, "gusts": len(s.wind.gusts)},
        "array": flown["geometry"].name,
        "method": summary.get("method"),
        "flight": {
            "duration_s": log.duration,
            "sweeps": len(plan.sweeps),
            "flights": 1 + max(sw.flight for sw in plan.sweeps),
            "height_agl_std_m": realism["height_agl_std"],
            "cross_track_rms_m": realism["cross_track_rms"],
            "coverage_pct": cov["coverage_pct"],
            "samples_per_cell_mean": cov["samples_per_cell_mean"],
            "samples_per_cell_std": cov["samples_per_cell_std"],
            "pitch_forward_deg": realism["pitch_forward_deg"],
            "pitch_backward_deg": realism["pitch_backward_deg"],
            "real_time_factor": log.duration / max(timer.timings.get("fly", 0.0), 1e-9),
        },
        "radar": {"a_scans": int(tl.n), "samples_per_scan": s.radar.n_samples,
                  "flagged_position": int(np.count_nonzero(F.position_quality(tl.flags) != F.POS_RTK_FIXED))},
        "targets": target_rows(s, metrics),
        "detection": {"pd": json_safe(match.get("pd")), "false_alarms": int(match.get("false_alarms", 0)),
                      "false_alarms_per_m2": json_safe(match.get("false_alarms_per_m2", 0.0)),
                      "detections": int(summary.get("n_detections", 0))},
        "processing": {"counts": summary.get("counts", {}), "chain_timing_s": summary.get("timings_s", {}),
                       "notes": summary.get("notes", [])},
        "versions": _versions(),
    }
    if "roc" in metrics:  # Pd vs false alarms per m^2 as the CFAR threshold sweeps (gprsar.metrics.roc)
        report["roc"] = metrics["roc"]
    with timer.stage("report"):
        figures: dict[str, Any] = {}
        if artifacts:
            products = load_products(run)
            figures = write_figures(s, run, flown, products, counts, cells, metrics, report["targets"])
            write_recording(s, run, flown, products)
    report["timing_s"] = {k: float(v) for k, v in timer.timings.items()}
    report["timing_s"]["total"] = float(sum(v for k, v in timer.timings.items() if k != "total"))
    run.write_report(report)
    from scenarios.report_md import write_report_md

    write_report_md(report, figures, run.path)
    if show:
        print_run_summary(report)
    return report


def load_products(run: RunDir) -> SimpleNamespace:
    """What the run wrote and the report shows, read once: the dataset (no truth / raw), image, detections."""
    from gprsar.io.dataset import read_dataset

    return SimpleNamespace(rec=read_dataset(run.dataset_h5, with_truth=False, with_raw=False),
                           img=read_image(run.image_h5),
                           dets=json.loads((run.path / "detections.json").read_text()))


def write_figures(s: Scenario, run: RunDir, flown: dict[str, Any], products: SimpleNamespace, counts: np.ndarray,
                  cells: tuple[float, float], metrics: dict[str, Any] | None,
                  report_targets: list[dict[str, Any]]) -> dict[str, Any]:
    """The report's PNGs: planned vs flown path, samples per cell, cuts, detections, PSCR, B-scans."""
    from scenarios import figures as fg

    figs: dict[str, Any] = {}
    area = s.area.bounds
    log, plan = flown["log"], flown["plan"]
    rec, img = products.rec, products.img
    cmp_xy = 0.5 * (rec.tx_pos[:, :2] + rec.rx_pos[:, :2])
    figs["planned_vs_flown"] = fg.plot_planned_vs_flown(plan, log.pos_enu[:, :2], area, run.figure("path.png"),
                                                        measured_xy=cmp_xy[::max(1, len(cmp_xy) // 4000)])
    figs["flight_profile"] = fg.plot_flight_profile(log, plan, run.figure("flight_profile.png"))
    figs["samples_per_cell"] = fg.plot_samples_per_cell(counts, area, cells[1], cells[0],
                                                        run.figure("samples_per_cell.png"))
    dets = [SimpleNamespace(**d) for d in products.dets]
    matched = None
    if metrics and "match" in metrics:  # a duplicate (second detection on a found target) is no false alarm
        matched = [st in ("match", "duplicate") for st in metrics["match"]["detection_status"]]
    figs.update(fg.plot_image_products(img, s.scene.targets, dets, area, run.figures, matched=matched))
    figs["pscr_bars"] = fg.plot_pscr_bars(report_targets, run.figure("pscr.png"))
    along = cmp_xy[:, 1]
    if rec.sweep is not None:
        figs["bscans"] = fg.plot_bscans_per_sweep(rec.samples, rec.t_axis(), rec.sweep, rec.channel, along,
                                                  run.figures / "bscans", channel_to_plot=int(rec.channel[0]))
    return figs


def write_recording(s: Scenario, run: RunDir, flown: dict[str, Any], products: SimpleNamespace) -> None:
    """recording.rrd: area and targets, flight path and wind, A-scans, a B-scan per sweep, image, detections."""
    from scenarios.rerun_recording import RerunRecorder

    log, plan = flown["log"], flown["plan"]
    planned = np.array([[sw.x, y, plan.height_agl] for sw in plan.sweeps for y in (sw.y_start, sw.y_end)])
    rec, img, dets = products.rec, products.img, products.dets
    with RerunRecorder(run.recording_rrd, name=s.name) as rr:
        rr.log_area(s.area.bounds, s.scene.targets)
        step = max(1, log.t.size // 5000)
        rr.log_flight(log.t[::step], log.pos_enu[::step], log.q_body_to_enu[::step], log.wind_enu[::step],
                      planned_path=planned)
        rr.log_ascans(rec.time, rec.samples, rec.dt, t0=rec.t0)
        ch0 = rec.channel == rec.channel[0]
        for k in np.unique(rec.sweep[ch0]):
            sel = ch0 & (rec.sweep == k)
            rr.log_bscan(int(k), rec.samples[sel].T)
        rr.log_image_slices(img)
        if dets:
            rr.log_detections(np.array([[d["x"], d["y"], d["z"]] for d in dets]),
                              np.array([d["score"] for d in dets]))


def print_run_summary(report: dict[str, Any]) -> None:
    """The closing table: per target PSCR, detected, position error; totals."""
    rows = []
    for t in report["targets"]:
        p = t["pscr_db"]
        rows.append({"id": t["id"], "label": t["label"], "depth m": f"{t['depth_m']:.3f}",
                     "PSCR psm dB": "-" if p.get("psm") is None else f"{p['psm']:.1f}",
                     "PSCR masked SAR dB": "-" if p.get("masked_sar") is None else f"{p['masked_sar']:.1f}",
                     "detected": "yes" if t["detected"] else "no",
                     "pos. error m": "-" if t["position_error_m"] is None else f"{t['position_error_m']:.3f}"})
    console = Console(width=140)  # the tables are read in logs as well as terminals
    print_summary_table(rows, f"{report['scenario']} {report['scheme']} seed {report['seed']}: targets", console)
    fl, d, tm = report["flight"], report["detection"], report["timing_s"]
    totals = [{"Pd": "-" if d["pd"] is None else f"{d['pd']:.2f}",
               "false alarms /m2": "-" if d["false_alarms_per_m2"] is None else f"{d['false_alarms_per_m2']:.3f}",
               "flight time s": f"{fl['duration_s']:.0f}", "coverage %": f"{fl['coverage_pct']:.1f}",
               "AGL std m": f"{fl['height_agl_std_m']:.3f}",
               "processing s": f"{tm.get('process+detect+score', 0.0):.1f}", "total s": f"{tm['total']:.1f}"}]
    print_summary_table(totals, "totals", console)


def scenario_as_dict(s: Scenario) -> dict[str, Any]:
    """The scenario as plain data (for logging next to a run)."""
    return json.loads(json.dumps(asdict(s), default=str))
