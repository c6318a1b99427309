"""The twin's virtual radar: A-scans synthesised by the forward model along the twin's TRUE antenna positions,
at the radar's own cadence, served over a serial port (a pseudo-terminal) with the hil.radar protocol.

Clock. The radar's free-running clock reads radar = offset + (1 + drift) * vehicle time (the vehicle clock is
the simulation clock, the one time_boot_ms counts), so the bench has a real offset and drift to estimate. The
RadarDevice schedules step k at its trigger time on that clock (SPEEDUP x faster than the wall clock when the
simulation runs SPEEDUP x faster).

Trigger output. Like the real system's trigger line into the autopilot's capture input, the first step of
every switching cycle calls `on_trigger(t_vehicle, cycle)`: the twin vehicle sends it as CAMERA_TRIGGER
(time_usec on the vehicle clock, seq = cycle), which is how the bench maps radar time to vehicle time.

Samples. For each step the true reference-point pose at the trigger time (hil.twin.truth_history) and the
array's body offsets give the TX/RX phase centres; `synthesize` is called for the step's channels with one
realisation of the scene (fixed seed, and the scenario's realisation area: gprsar.forward.realisation_area, the
offline runner's too, so both see the same ground) and the flight's nadir surface echo as the noise
and coupling reference, a new noise stream per step. The impulse responses are sent as int16 counts of
`amplitude_scale` [1/m per count] (full scale FULL_SCALE_MARGIN x the nominal surface echo; clipped samples are
counted). The synthesis runs in a worker process (the numba kernels hold the GIL; the flight core keeps its
own core) or in-process (`workers=0`, for tests).
"""

from __future__ import annotations

import logging
import math
import multiprocessing
import time
import zipfile
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Callable

import numpy as np

from gprsar.frames import quat_to_matrix
from gprsar.radar.array_presets import ArrayGeometry, array_preset
from gprsar.radar.config import RadarConfig
from gprsar.scene import Scene
from hil.radar.device import StepRequest
from hil.twin.truth_history import TruthHistory

if TYPE_CHECKING:
    from scenarios.model import Scenario

logger = logging.getLogger(__name__)

FULL_SCALE_MARGIN = 8.0  # int16 full scale / the nominal nadir surface echo amplitude [-]


@dataclass(frozen=True)
class RadarClock:
    """radar time [s] = offset_s + (1 + drift_ppm 1e-6) * vehicle time [s]."""

    offset_s: float = 1000.0  # the radar has been powered for a while
    drift_ppm: float = 40.0

    def radar_time(self, t_vehicle: float) -> float:
        """Radar clock [s] at vehicle time t_vehicle [s]."""
        return self.offset_s + (1.0 + self.drift_ppm * 1e-6) * t_vehicle

    def vehicle_time(self, t_radar: float) -> float:
        """Vehicle time [s] at radar clock t_radar [s]."""
        return (t_radar - self.offset_s) / (1.0 + self.drift_ppm * 1e-6)


@dataclass(frozen=True)
class SynthesisSpec:
    """What the synthesis needs (picklable, sent once to the worker): scene, radar, array preset, seed, area
    [m] where the scene is realised, surface_ref [1/m] the flight's nadir surface echo."""

    scene: Scene
    radar: RadarConfig
    array: str
    seed: int
    area: tuple[float, float, float, float]
    surface_ref: float


_worker_spec: SynthesisSpec | None = None


def _init_worker(spec: SynthesisSpec) -> None:
    """The worker's state; one numba thread: a 2-scan step is too small to share, and the flight core and the
    bench need the other cores (measured: 20 ms per step with the default threads, 5 ms with one)."""
    global _worker_spec
    import numba

    numba.set_num_threads(1)
    _worker_spec = spec


def _synthesize(spec: SynthesisSpec | None, tx: np.ndarray, rx: np.ndarray, channel: np.ndarray,
                q: np.ndarray, stream: int) -> np.ndarray:
    """Impulse responses [n, Ns] float32 of one step (in the worker, spec None: the worker's own)."""
    from gprsar.forward.synthesize import synthesize

    sp = spec or _worker_spec
    if sp is None:
        raise RuntimeError("the synthesis worker was not initialised")
    return synthesize(sp.scene, sp.radar, array_preset(sp.array), tx, rx, channel, q, seed=sp.seed, area=sp.area,
                      surface_ref=sp.surface_ref, noise_stream=stream).samples


def scenario_synthesis_spec(s: "Scenario") -> SynthesisSpec:
    """The virtual radar's synthesis of scenario `s`: its scene, radar and seed, its ground realised over the
    offline runner's area (gprsar.forward.realisation_area), the surface echo at the planned height [m]."""
    from gprsar.forward.noise_floor import nadir_surface_echo
    from gprsar.forward.realisation_area import realisation_area

    return SynthesisSpec(s.scene, s.radar, s.radar.array, s.seed, realisation_area(s.area.bounds),
                         nadir_surface_echo(s.scene.layers[0].eps_r, s.flight.height_agl))


@dataclass
class VirtualRadarCounters:
    """Steps synthesised, samples clipped at int16 full scale, steps without a pose (zeros sent), triggers."""

    steps: int = 0
    clipped: int = 0
    no_pose: int = 0
    triggers: int = 0
    calls: int = 0  # synthesis calls (one per switching cycle)
    synth_s: float = 0.0  # wall time spent synthesising [s]


class VirtualRadar:
    """FrameSource of a RadarDevice: `source(StepRequest)` -> int16 arrays, one per channel of the step."""

    def __init__(self, spec: SynthesisSpec, history: TruthHistory, *, clock: RadarClock | None = None,
                 on_trigger: Callable[[float, int], None] | None = None, workers: int = 1,
                 pose_wait_s: float = 5.0, max_lead_s: float = 1.0) -> None:
        """workers: 1 = a worker process, 0 = in-process; pose_wait_s [s wall]: longest wait for the truth of a
        trigger time the simulation has not reached yet; max_lead_s [s]: how far the simulation may run ahead
        of the radar (may_step)."""
        self.spec, self.history = spec, history
        self.geometry: ArrayGeometry = array_preset(spec.array)
        self.clock = clock or RadarClock()
        self.on_trigger = on_trigger
        self.pose_wait_s = float(pose_wait_s)
        self.amplitude_scale = FULL_SCALE_MARGIN * spec.surface_ref / 32767.0  # [1/m per count]
        self.counters = VirtualRadarCounters()
        self._truth: list[tuple] = []  # (cycle, step, channel row, t_vehicle, tx xyz, rx xyz) per A-scan
        self._cycle_cache: dict[tuple[int, int], tuple] = {}  # (cycle, step) -> (counts, tx, rx, channel rows)
        self.last_t = -math.inf  # vehicle time of the last step served [s]
        self.max_lead_s = float(max_lead_s)
        self.streaming: Callable[[], bool] = lambda: False  # set by the owner: is the radar device streaming
        self._row = {(int(t), int(r)): k for k, (t, r) in enumerate(self.geometry.channels)}
        self._pool: ProcessPoolExecutor | None = None
        if workers:
            self._pool = ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn"),
                                             initializer=_init_worker, initargs=(spec,))
            self._warm_up()

    def _warm_up(self) -> None:
        """One synthesis in the worker before the radar starts: its imports, the numba kernels and the scene's
        realisation take seconds, which would otherwise put the first cycles that far behind."""
        g = self.geometry
        x0, x1, y0, y1 = self.spec.area
        p = np.array([0.5 * (x0 + x1), 0.5 * (y0 + y1), 1.5])
        ch = np.array(g.steps[0], dtype=np.int16)
        q = np.repeat(np.array([[1.0, 0.0, 0.0, 0.0]]), ch.size, axis=0)
        t0 = time.perf_counter()
        self._pool.submit(_synthesize, None, p + g.tx_offset_body[g.channels[ch, 0]],
                          p + g.rx_offset_body[g.channels[ch, 1]], ch, q, 0).result()
        logger.info("synthesis worker ready in %.1f s", time.perf_counter() - t0)

    def device_clock(self, speedup: float, t_vehicle_now: Callable[[], float]) -> Callable[[], float]:
        """The RadarDevice `clock` (with epoch 0) for a device created with `speedup`: radar time / speedup [s]."""
        return lambda: self.clock.radar_time(t_vehicle_now()) / speedup

    def _pose(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """The true poses at times t [s]: waits (bounded) while t is ahead of the simulation, None once forgotten."""
        t_end = time.monotonic() + self.pose_wait_s
        while True:
            pose = self.history.at(t)
            if pose is not None or time.monotonic() > t_end or not t.min() >= self.history.oldest_t:
                return pose
            time.sleep(0.001)

    def source(self, req: StepRequest) -> list[np.ndarray]:
        """The step's int16 A-scans synthesised at the true antenna positions of its trigger time.

        A whole switching cycle is synthesised in one call (the per-call set-up dominates a 2-scan step), once
        the simulation has passed its last step: a step is served at most one cycle after its trigger time,
        which the bench does not see (every frame carries its trigger time)."""
        t_v = self.clock.vehicle_time(req.timestamp_us * 1e-6)
        if req.step == 0 and self.on_trigger is not None:
            self.on_trigger(t_v, req.cycle)
            self.counters.triggers += 1
        n_s = req.settings.n_samples
        key = (req.cycle, req.step)
        if key not in self._cycle_cache:
            self._synthesize_cycle(req, t_v)
        counts, tx, rx, ch = self._cycle_cache.pop(key)
        self.last_t = t_v
        if counts is None:  # outside the simulated window: the radar still sends its step, of zeros
            return [np.zeros(n_s, np.int16) for _ in req.channels]
        for k in range(len(ch)):
            self._truth.append((req.cycle, req.step, int(ch[k]), t_v, *tx[k], *rx[k]))
        if counts.shape[1] != n_s:
            raise ValueError(f"synthesised {counts.shape[1]} samples, the radar is configured for {n_s}")
        return [counts[k] for k in range(len(ch))]

    def _synthesize_cycle(self, req: StepRequest, t_v: float) -> None:
        """Fill the cache with steps req.step.. of req's cycle (their poses once simulated)."""
        s, g = req.settings, self.geometry
        steps = list(range(req.step, s.n_steps))
        t_steps = np.array([self.clock.vehicle_time((req.timestamp_us + (j - req.step) * s.step_period_us) * 1e-6)
                            for j in steps])
        t_steps[0] = t_v
        pose = self._pose(t_steps)
        if pose is None:
            self.counters.no_pose += len(steps)
            for j in steps:
                self._cycle_cache[(req.cycle, j)] = (None, None, None, ())
            return
        p, q = pose
        rows, tx, rx, qn, step_of = [], [], [], [], []
        for i, j in enumerate(steps):
            ch = np.array([self._row[c] for c in s.step_channels(j)], dtype=np.int16)
            rot = quat_to_matrix(q[i:i + 1])[0]
            rows.append(ch)
            tx.append(p[i] + g.tx_offset_body[g.channels[ch, 0]] @ rot.T)
            rx.append(p[i] + g.rx_offset_body[g.channels[ch, 1]] @ rot.T)
            qn.append(np.repeat(q[i:i + 1], ch.size, axis=0))
            step_of += [j] * ch.size
        ch_all, tx_all, rx_all, q_all = np.concatenate(rows), np.vstack(tx), np.vstack(rx), np.vstack(qn)
        stream = 1 + req.cycle * len(g.steps) + req.step
        t0 = time.perf_counter()
        if self._pool is not None:
            y = self._pool.submit(_synthesize, None, tx_all, rx_all, ch_all, q_all, stream).result()
        else:
            y = _synthesize(self.spec, tx_all, rx_all, ch_all, q_all, stream)
        self.counters.synth_s += time.perf_counter() - t0
        self.counters.steps += len(steps)
        self.counters.calls += 1
        counts = np.rint(np.asarray(y, dtype=np.float64) / self.amplitude_scale)
        self.counters.clipped += int(np.sum(np.abs(counts) > 32767))
        counts = np.clip(counts, -32767, 32767).astype(np.int16)
        step_of = np.array(step_of)
        for j in steps:
            sel = step_of == j
            self._cycle_cache[(req.cycle, j)] = (counts[sel], tx_all[sel], rx_all[sel], ch_all[sel])

    def may_step(self, t_sim: float) -> bool:
        """Back-pressure for the real-time driver: False while the simulation at t_sim [s] is more than
        `max_lead_s` ahead of the last step the radar served (its synthesis would be left behind)."""
        return not (math.isfinite(self.last_t) and t_sim - self.last_t > self.max_lead_s and self.streaming())

    def save_truth(self, path: str) -> int:
        """The true antenna positions of every A-scan sent (npz: cycle, step, channel, t [s], tx, rx [m ENU]);
        the bench compares its geo-referencing against them. Returns the number of rows."""
        a = np.array(self._truth, dtype=np.float64).reshape(-1, 10)
        np.savez_compressed(path, cycle=a[:, 0].astype(np.int64), step=a[:, 1].astype(np.int16),
                            channel=a[:, 2].astype(np.int16), t=a[:, 3], tx_pos=a[:, 4:7], rx_pos=a[:, 7:10])
        return int(a.shape[0])

    def close(self) -> None:
        """Stop the worker process."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


TRUTH_KEYS = ("cycle", "step", "channel", "t", "tx_pos", "rx_pos")  # VirtualRadar.save_truth's arrays


def read_radar_truth(path: str | Path) -> dict[str, np.ndarray]:
    """The virtual radar's truth file (VirtualRadar.save_truth) as arrays; ValueError naming what is missing."""
    try:
        with np.load(path, allow_pickle=False) as z:
            missing = [k for k in TRUTH_KEYS if k not in z.files]
            if missing:
                raise ValueError(f"{path} is not a virtual-radar truth file: no {', '.join(missing)}")
            truth = {k: z[k] for k in TRUTH_KEYS}
    except (OSError, EOFError, zipfile.BadZipFile) as exc:  # not an npz, or cut short
        raise ValueError(f"{path} is not a readable virtual-radar truth file ({exc})") from exc
    n = truth["t"].shape[0]
    if any(truth[k].shape[0] != n for k in TRUTH_KEYS):
        raise ValueError(f"{path}: truth arrays of different lengths")
    return truth


def trigger_events(truth: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The radar's trigger events (t [s] vehicle clock, step, cycle) of a truth file, one per step, in time order."""
    _, first = np.unique(np.stack([truth["cycle"], truth["step"].astype(np.int64)], axis=1), axis=0,
                         return_index=True)
    first = first[np.argsort(truth["t"][first], kind="stable")]
    return truth["t"][first], truth["step"][first].astype(np.int64), truth["cycle"][first].astype(np.int64)
