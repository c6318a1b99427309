"""report.json / report.md of a bench session: targets (PSCR, detected), detection, what the links carried,
and, when an offline run of the same scenario is given, its PSCR per target beside the bench's."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from gprsar.io.json_values import json_safe
from scenarios.model import Scenario


def _pscr(row: dict[str, Any]) -> float | None:
    return (row.get("pscr_db") or {}).get("psm")


def write_bench_report(s: Scenario, out: Path, session: dict[str, Any], summary: dict[str, Any],
                       offline: dict[str, Any] | None, *, speedup: float, wall_s: float,
                       true_positions: dict[str, Any] | None = None,
                       same_flight: dict[str, Any] | None = None) -> dict[str, Any]:
    """Write report.json and report.md into `out`; returns the report dict. offline: an offline run's report
    (another flight of the scenario); true_positions: the process summary of the same recording with the
    twin's true antenna positions; same_flight: the process summary of the offline chain on the flight the
    bench flew (hil.bench.same_flight)."""
    from scenarios.runner import target_rows

    metrics = summary.get("metrics", {})
    match = metrics.get("match", {})
    rows = target_rows(s, metrics)
    if offline is not None:
        _beside(rows, offline["targets"], "offline_pscr_db", "offline_detected", "delta_pscr_db")
    if same_flight is not None:
        _beside(rows, target_rows(s, same_flight.get("metrics", {})), "same_flight_pscr_db", "same_flight_detected",
                "delta_same_flight_db")
        for r in rows:  # both images on the bench's slice (hil.bench.twin_session.same_slice_pscr)
            sl = (same_flight.get("same_slice") or {}).get(r["id"])
            r["same_slice_z_m"] = sl["z_m"] if sl else None
            r["delta_same_slice_db"] = sl["bench_db"] - sl["other_db"] if sl else None
    truth_pscr = ((true_positions or {}).get("metrics", {}).get("pscr_db", {}) or {}).get("psm", {})
    for r in rows:
        if true_positions is not None:
            r["true_positions_pscr_db"] = json_safe(truth_pscr.get(r["id"]))
    rec = session["recorder"]
    report = {
        "scenario": s.name, "mode": "hil", "scheme": session["scheme"], "seed": s.seed, "speedup": speedup,
        "wall_s": wall_s, "targets": rows,
        "detection": {"pd": json_safe(match.get("pd")), "false_alarms": int(match.get("false_alarms", 0)),
                      "false_alarms_per_m2": json_safe(match.get("false_alarms_per_m2", 0.0)),
                      "detections": int(summary.get("n_detections", 0))},
        "radar": {"frames": rec["frames"], "written": rec["written"], "off_sweep": rec["off_sweep"],
                  "no_pose": rec["no_pose"], "rtk_not_fixed": rec["rtk_not_fixed"],
                  "parser": session["radar_parser"], "client": session["radar_client"]},
        "clock_map": session["clock_map"], "link": session["link"], "live": session["live"],
        "georeference_error": session.get("georeference_error"),
        "mission": {"items": session["mission_items"], "upload_s": session["upload_s"]},
        "offline": None if offline is None else {"pd": offline["detection"]["pd"],
                                                 "false_alarms": offline["detection"]["false_alarms"]},
        "same_flight": None if same_flight is None else _same_flight_summary(same_flight, rows),
    }
    report = json_safe(report)
    (out / "report.json").write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")
    lines = [f"# Bench (HIL) run: {s.name}", "",
             f"Scheme {report['scheme']}, seed {s.seed}, SPEEDUP {speedup:g}, {wall_s:.0f} s wall.", "",
             "| target | depth [m] | PSCR PSM [dB] | detected |"
             + (" same flight, true positions [dB] |" if true_positions is not None else "")
             + (" offline, same flight [dB] | difference [dB] | difference on one slice [dB] |"
                if same_flight is not None else "")
             + (" offline (make scenario) [dB] | difference [dB] |" if offline else ""),
             "|---|---|---|---|" + ("---|" if true_positions is not None else "")
             + ("---|---|---|" if same_flight is not None else "") + ("---|---|" if offline else "")]
    for r in rows:
        p = _pscr(r)
        cells = [r["id"], f"{r['depth_m']:.2f}", "-" if p is None else f"{p:.1f}", "yes" if r["detected"] else "no"]
        if true_positions is not None:
            tp = r.get("true_positions_pscr_db")
            cells.append("-" if tp is None else f"{tp:.1f}")
        if same_flight is not None:
            o, d = r.get("same_flight_pscr_db"), r.get("delta_same_flight_db")
            o = f"{o:.1f}" + ("" if r.get("same_flight_detected") == r["detected"] else " (detected: "
                              + ("yes" if r.get("same_flight_detected") else "no") + ")") if o is not None else "-"
            d1, z1 = r.get("delta_same_slice_db"), r.get("same_slice_z_m")
            cells += [o, "-" if d is None else f"{d:+.1f}", "-" if d1 is None else f"{d1:+.1f} (z {z1:.2f} m)"]
        if offline:
            o, d = r.get("offline_pscr_db"), r.get("delta_pscr_db")
            cells += ["-" if o is None else f"{o:.1f}", "-" if d is None else f"{d:+.1f}"]
        lines.append("| " + " | ".join(cells) + " |")
    det = report["detection"]
    rad = report["radar"]
    lines += ["", f"Pd {det['pd']}, {det['false_alarms']} false alarms ({det['false_alarms_per_m2']} per m²)"
              + (f"; offline on the same flight Pd {report['same_flight']['pd']}, "
                 f"{report['same_flight']['false_alarms']} false alarms" if same_flight is not None else "")
              + (f"; make scenario Pd {report['offline']['pd']}, {report['offline']['false_alarms']} false alarms"
                 if offline else "") + ".", "",
              (f"Bench against the offline chain on the same flight (triggers: "
               f"{report['same_flight']['trigger_events']}): |difference| mean "
               f"{report['same_flight']['abs_delta_db_mean']:.2f} dB, max {report['same_flight']['abs_delta_db_max']:.2f}"
               f" dB (on the bench's slice of each target: mean "
               f"{report['same_flight']['same_slice_abs_delta_db_mean'] or float('nan'):.2f} dB, max "
               f"{report['same_flight']['same_slice_abs_delta_db_max'] or float('nan'):.2f} dB); same targets "
               f"detected: {'yes' if report['same_flight']['same_detections'] else 'no'}."
               if same_flight is not None and report["same_flight"]["abs_delta_db_max"] is not None else ""),
              f"Radar: {rad['frames']} frames received, {rad['written']} written, {rad['off_sweep']} off the sweeps, "
              f"{rad['no_pose']} without a pose, {rad['rtk_not_fixed']} without RTK fixed; parser "
              f"{rad['parser'].get('crc_errors', 0)} CRC errors, {rad['parser'].get('seq_gaps', 0)} sequence gaps.",
              ("Geo-referencing error (bench TX positions vs the twin's true ones, rms x/y/z): "
               + "/".join(f"{v * 1000:.1f}" for v in report["georeference_error"]["rms_m"])
               + f" mm over {report['georeference_error']['scans']} scans." if report.get("georeference_error")
               else ""),
              f"Live imaging: {report['live']['sweeps_imaged']} sweeps, mean update "
              f"{report['live']['update_s_mean'] if report['live']['update_s_mean'] is not None else float('nan'):.2f} s, "
              f"{report['live']['detections_announced']} detections announced; a sweep's last frame to its image "
              f"updated: median {report['live'].get('frame_to_image_s_median') or float('nan'):.2f} s, max "
              f"{report['live'].get('frame_to_image_s_max') or float('nan'):.2f} s.", ""]
    (out / "report.md").write_text("\n".join(lines), encoding="utf-8")
    return report


def _beside(rows: list[dict[str, Any]], other: list[dict[str, Any]], pscr_key: str, detected_key: str,
            delta_key: str) -> None:
    """Put another run's PSCR [dB] and detection of each target beside the bench's, and the difference [dB]."""
    by_id = {r["id"]: r for r in other}
    for r in rows:
        o = by_id.get(r["id"], {})
        r[pscr_key] = _pscr(o) if o else None
        r[detected_key] = o.get("detected") if o else None
        a, b = _pscr(r), r[pscr_key]
        r[delta_key] = None if a is None or b is None else a - b


def _same_flight_summary(same_flight: dict[str, Any], rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Pd, false alarms and the bench-minus-same-flight PSCR statistics [dB] over the targets."""
    m = same_flight.get("metrics", {}).get("match", {})
    d = [abs(r["delta_same_flight_db"]) for r in rows if r.get("delta_same_flight_db") is not None]
    d1 = [abs(r["delta_same_slice_db"]) for r in rows if r.get("delta_same_slice_db") is not None]
    return {"pd": m.get("pd"), "false_alarms": int(m.get("false_alarms", 0)),
            "abs_delta_db_mean": sum(d) / len(d) if d else None, "abs_delta_db_max": max(d) if d else None,
            "same_slice_abs_delta_db_mean": sum(d1) / len(d1) if d1 else None,
            "same_slice_abs_delta_db_max": max(d1) if d1 else None,
            "same_detections": all(r.get("same_flight_detected") == r["detected"] for r in rows),
            "trigger_events": same_flight.get("trigger_events")}
