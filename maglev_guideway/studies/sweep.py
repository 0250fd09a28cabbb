"""Parameter and speed sweeps of the moving-load scenario (``maglev-guideway sweep``).

A sweep is the product of the ``--vary`` values (parameter combinations) times the speeds. One
*run* is one simulation of the scenario of :func:`maglev_guideway.model.simulate` at one speed
and one parameter combination; the midspan deflections at every load position p = vt/L are read
from that one run. Per run:

* R_d(p): midspan deflection of each deck (m, downward +) when the load front is at vt = p L
  (linear in time between steps; positions that are multiples of 1/N are time steps);
* I(p) = R_d(p)/R_s − 1 (Eq. 46), R_s the maximum static midspan deflection (load centred,
  :func:`~maglev_guideway.model.centred_static_midspan`);
* the peak midspan deflection over the whole run (until the load has left the span plus
  ``simulate.free_vibration_time``) and its impact factor (``simulate``'s summary values);
* S = πv/(L ω₁) (Eq. 47, :func:`~maglev_guideway.model.speed_parameter`), ω₁ of the structure.

**With a vehicle** (:attr:`SweepSpec.vehicle`, ``--vehicle-config``) one run is instead the
monolithic coupled run of the vehicle over the guideway (:func:`~.coupled.run_coupled`, strong
coupling; the vehicle starts in steady levitation over the rail it reads at t = 0,
:meth:`~.coupled.CoupledRun.start_on_rail`, so that an irregularity under the magnets at the
start is not met as a step) at one vehicle speed and one parameter combination (e.g. of the ``irregularity.*``
keys: ``--vary irregularity.amplitude=...``, ``--vary irregularity.psd.preset=...``); per run
(:func:`vehicle_run_outputs`): the gap rms (the largest over the magnets of the rms of each
magnet's gap about its mean, :func:`~.comfort.gap_rms`), the largest gap deviation from
the nominal gap (over every RK4 substep), and the ride comfort of the car body from its floor
accelerations (:func:`~.comfort.car_ride_comfort`: Sperling's Wz and the ISO 2631-1 Wk rms, the
largest over the floor points front, centre, rear; the largest over the cars), with the midspan
peaks and the levitation status. One task per run; the layout is :data:`VEHICLE_LAYOUT`.

Work is split into *tasks* (one parameter combination × up to ``chunk`` adjacent speeds), each
run vectorised over its speeds by :func:`~.batch.run_batch`. The split depends only on the sweep,
never on the executor or the number of workers, so the serial, local-process and Dask executors
give bit-identical numbers. An interrupted sweep (KeyboardInterrupt) keeps the tasks that had
finished: unfinished entries are NaN (null in JSON) and ``complete`` is false.
"""
from __future__ import annotations

import concurrent.futures
import csv
import itertools
import json
import math
import multiprocessing
import os
import signal
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

import numpy as np

from ..model import (ConfigError, GuidewayParameters, MODEL_KEY_SPECS, from_flat, load_config, simulate,
                     speed_parameter, to_flat)
from .batch import TIME_STEP_RULES, run_batch, run_params, structure_of, time_steps
from ..blas import blas_threads
from ..config import parse_value
from ..jsonsafe import finite_json
from .progress import Progress
from .comfort import car_ride_comfort, gap_rms
from .coupled import CoupledResult, run_coupled
from ..vehicle.params import VehicleParams

FloatArray = np.ndarray

#: Default load positions p = vt/L (those of Figs 8-9 of the paper).
DEFAULT_POSITIONS: tuple[float, ...] = (0.1, 0.3, 0.5, 0.7, 0.9)
#: Speeds per task (adjacent speeds of one parameter combination run as one batch).
DEFAULT_CHUNK = 16
#: Keys that the sweep sets itself.
RESERVED_KEYS = ("load.speed",)
EXECUTORS = ("local", "serial", "dask")
#: s to reach a Dask scheduler given by address (``dask=ADDRESS``) before the sweep refuses it.
DASK_CONNECT_TIMEOUT_S = 5.0

LAYOUT = ("Arrays named [combos][speeds][positions] are nested lists indexed by parameter combination c "
          "(the row-major product of the --vary values in the order given, the last key varying fastest; "
          "'combos' lists each combination's values), speed i ('speeds', m/s) and load position j "
          "('positions', load front at vt = p*L). [combos][speeds] arrays have no position axis, "
          "[combos] arrays are per combination. Entries of runs that did not finish are null.")


# --- parsing ----------------------------------------------------------------------------------


#: The most values one range of a sweep may have (``--speeds``, ``--vary``): a range is a
#: request for that many simulations, refused before anything is allocated.
MAX_RANGE_VALUES: int = 100_000


def parse_range(text: str, what: str, max_values: int = MAX_RANGE_VALUES) -> list[float]:
    """``A:B:N`` (N values, A to B, linear), ``A:B:N:log`` (geometric) or ``v1,v2,...``; at most
    ``max_values`` values.

    Raises:
        ValueError: with a one-line message naming ``what``.
    """
    text = text.strip()
    if ":" in text:
        parts = text.split(":")
        if len(parts) not in (3, 4) or (len(parts) == 4 and parts[3] not in ("lin", "log")):
            raise ValueError(f"{what}: invalid range {text!r}; expected A:B:N or A:B:N:log")
        try:
            a, b = float(parts[0]), float(parts[1])
            n_float = float(parts[2])
        except ValueError:
            raise ValueError(f"{what}: invalid range {text!r}; A and B must be numbers and N an integer") from None
        if not (math.isfinite(a) and math.isfinite(b)) or not n_float.is_integer() or n_float < 1:
            raise ValueError(f"{what}: invalid range {text!r}; A and B must be finite and N an integer >= 1")
        if n_float > max_values:
            raise ValueError(f"{what}: invalid range {text!r}: N = {n_float:g} values; allowed: N <= {max_values} "
                             "(each value is a simulation)")
        n = int(n_float)
        if n == 1 and a != b:
            raise ValueError(f"{what}: invalid range {text!r}; N = 1 needs A = B")
        if len(parts) == 4 and parts[3] == "log":
            if a <= 0 or b <= 0:
                raise ValueError(f"{what}: invalid range {text!r}; a log range needs A, B > 0")
            return np.geomspace(a, b, n).tolist()
        return np.linspace(a, b, n).tolist()
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise ValueError(f"{what}: invalid list {text!r}; expected numbers separated by commas") from None
    if not values or not all(math.isfinite(v) for v in values):
        raise ValueError(f"{what}: invalid list {text!r}; expected finite numbers separated by commas")
    return values


def parse_vary(item: str) -> tuple[str, list[Any]]:
    """``key=A:B:N[:log]`` or ``key=v1,v2,..`` (values in YAML syntax, e.g. formulations)."""
    key, sep, raw = item.partition("=")
    key = key.strip()
    if not sep or not key or not raw.strip():
        raise ValueError(f"--vary {item!r}: expected key=A:B:N or key=v1,v2,...")
    if key not in MODEL_KEY_SPECS:
        raise ConfigError(f"{key}: unknown model key; known keys: {', '.join(MODEL_KEY_SPECS)}")
    if key in RESERVED_KEYS:
        raise ValueError(f"--vary {key}: the sweep sets the speed itself; use --speeds")
    spec = MODEL_KEY_SPECS[key]
    if spec.choices is None and (":" in raw or _all_numbers(raw)):
        values: list[Any] = parse_range(raw, f"--vary {key}")
        if spec.kind is int:
            values = [int(v) if float(v).is_integer() else v for v in values]
    else:
        values = [parse_value(v.strip()) for v in raw.split(",") if v.strip()]
    return key, [spec.parse(v) for v in values]


def _all_numbers(raw: str) -> bool:
    try:
        [float(v) for v in raw.split(",") if v.strip()]
    except ValueError:
        return False
    return True


# --- the sweep --------------------------------------------------------------------------------


@dataclass(frozen=True)
class SweepSpec:
    """What to sweep.

    Attributes:
        config: parameter YAML (None: the shipped one).
        overrides: ``--set`` values (flat dotted keys).
        varied: (key, values) per ``--vary``, in order; the grid is their product.
        speeds: v (m/s).
        positions: load front positions p = vt/L.
        steps_per_span: N of :func:`~.batch.time_steps`.
        time_step: the time-step rule of :func:`~.batch.time_steps`.
        chunk: speeds per task.
        vehicle: a vehicle (e.g. the EMS car): each run is then the coupled run of this vehicle
            at each speed (``--speeds`` sets the vehicle's speed; positions, steps_per_span,
            time_step and chunk are not used).
    """

    config: str | None = None
    overrides: tuple[tuple[str, Any], ...] = ()
    varied: tuple[tuple[str, tuple[Any, ...]], ...] = ()
    speeds: tuple[float, ...] = ()
    positions: tuple[float, ...] = DEFAULT_POSITIONS
    steps_per_span: int = 400
    time_step: str = "span"
    chunk: int = DEFAULT_CHUNK
    vehicle: VehicleParams | None = None

    def validate(self) -> None:
        """Check the sweep's own settings.

        Raises:
            ConfigError: naming the option, the value and what is allowed.
        """
        if not self.speeds:
            raise ConfigError("--speeds: no speeds; allowed: A:B:N or v1,v2,... (m/s, > 0)")
        if self.vehicle is not None:
            for v in self.speeds:
                if not (math.isfinite(v) and v > 0.0):
                    raise ConfigError(f"--speeds: invalid value {v!r}; allowed: > 0 [m/s] (the vehicle's speed)")
        speed_spec = MODEL_KEY_SPECS["load.speed"]
        for v in self.speeds:
            try:
                speed_spec.parse(v)
            except ConfigError:
                raise ConfigError(f"--speeds: invalid value {v!r}; allowed: {speed_spec.allowed()} [m/s]") from None
        if not self.positions:
            raise ConfigError("--positions: no positions; allowed: p1,p2,... (load front vt/L)")
        if self.steps_per_span < 1:
            raise ConfigError(f"--steps-per-span: invalid value {self.steps_per_span}; allowed: an integer >= 1")
        if self.time_step not in TIME_STEP_RULES:
            raise ConfigError(f"--time-step: invalid value {self.time_step!r}; allowed: one of "
                              + ", ".join(TIME_STEP_RULES))
        if self.chunk < 1:
            raise ConfigError(f"--chunk: invalid value {self.chunk}; allowed: an integer >= 1")
        keys = [k for k, _ in self.varied]
        for key in keys:
            if keys.count(key) > 1:
                raise ConfigError(f"--vary {key}: given more than once")
            if key in dict(self.overrides):
                raise ConfigError(f"--vary {key}: also given with --set")
            if not dict(self.varied)[key]:
                raise ConfigError(f"--vary {key}: no values")
        for key in dict(self.overrides):
            if key in RESERVED_KEYS:
                raise ConfigError(f"--set {key}: the sweep sets the speed itself; use --speeds")

    def combos(self) -> list[dict[str, Any]]:
        """The parameter combinations (row-major product, last key fastest)."""
        keys = [k for k, _ in self.varied]
        return [dict(zip(keys, values)) for values in itertools.product(*(v for _, v in self.varied))]

    def combo_params(self) -> list[GuidewayParameters]:
        """Validated parameters of each combination.

        Raises:
            ConfigError: an invalid value or a model that cannot be time-integrated.
        """
        base = dict(self.overrides)
        out = []
        for combo in self.combos():
            params = load_config(self.config, {**base, **combo})
            out.append(params)
        return out


@dataclass(frozen=True)
class SweepTask:
    """One unit of work: one parameter combination at some adjacent speeds (picklable)."""

    combo: int
    speed_index: tuple[int, ...]
    speeds: tuple[float, ...]
    flat: tuple[tuple[str, Any], ...]
    positions: tuple[float, ...]
    steps_per_span: int
    time_step: str


@dataclass
class TaskResult:
    """The result of a :class:`SweepTask` (arrays over its speeds first)."""

    combo: int
    speed_index: tuple[int, ...]
    dt: FloatArray
    steps: np.ndarray
    at_positions: FloatArray       # (speeds, positions, [bridge, rail]) m
    peaks: FloatArray              # (speeds, [bridge, rail]) m
    static: tuple[float, float]    # R_s (bridge, rail) m
    omega1: float
    wall_time_s: float


def run_task(task: SweepTask) -> TaskResult:
    """Run one task (in any process): :func:`run_batch`, or ``simulate`` per speed when
    ``integrator.method`` is not ``exact``."""
    wall0 = time.perf_counter()
    params = from_flat(dict(task.flat))
    speeds = np.asarray(task.speeds, dtype=float)
    positions = np.asarray(task.positions, dtype=float)
    with blas_threads(1):
        st = structure_of(params)
        if params.integrator == "exact":
            res = run_batch(params, speeds, positions, task.steps_per_span, task.time_step)
            dt, steps, at, peaks = res.dt, res.steps, res.at_positions, res.peaks
        else:
            dt, _ = time_steps(params, speeds, task.steps_per_span, task.time_step)
            steps = np.zeros(speeds.size, dtype=np.int64)
            at = np.empty((speeds.size, positions.size, 2))
            peaks = np.empty((speeds.size, 2))
            for i, (v, h) in enumerate(zip(speeds, dt)):
                r = simulate(run_params(params, float(v), float(h)), st.guideway)
                steps[i] = r.time.size - 1
                for o, name in enumerate(("bridge_mid", "rail_mid")):
                    at[i, :, o] = np.interp(positions * params.span_length / v, r.time, r.histories[name])
                    peaks[i, o] = r.summary[f"{name}_peak_m"]
    return TaskResult(task.combo, task.speed_index, np.asarray(dt), np.asarray(steps), at, peaks,
                      (st.static["bridge"], st.static["rail"]), st.omega1, time.perf_counter() - wall0)


def make_tasks(spec: SweepSpec, params: Sequence[GuidewayParameters]) -> list[SweepTask]:
    """Split the sweep into tasks: per combination, speeds sorted and cut into chunks."""
    order = np.argsort(np.asarray(spec.speeds, dtype=float), kind="stable")
    tasks = []
    for c, p in enumerate(params):
        flat = tuple(sorted(to_flat(p).items()))
        for start in range(0, order.size, spec.chunk):
            idx = tuple(int(i) for i in order[start:start + spec.chunk])
            tasks.append(SweepTask(c, idx, tuple(float(spec.speeds[i]) for i in idx), flat,
                                   tuple(spec.positions), spec.steps_per_span, spec.time_step))
    return tasks


class _Completion:
    """What a sweep's (C, S) mask ``completed`` (combination × speed: the run finished) says."""

    completed: np.ndarray

    @property
    def runs(self) -> int:
        """Runs performed (one per finished speed and parameter combination)."""
        return int(np.count_nonzero(self.completed))

    @property
    def complete(self) -> bool:
        """Every run finished."""
        return bool(self.completed.all())


@dataclass
class SweepResult(_Completion):
    """All results of a sweep; NaN where a run did not finish."""

    spec: SweepSpec
    combos: list[dict[str, Any]]
    params: list[GuidewayParameters]
    at_positions: FloatArray          # (C, S, P, 2) m
    peaks: FloatArray                 # (C, S, 2) m
    dt: FloatArray                    # (C, S) s
    steps: FloatArray                 # (C, S)
    static: FloatArray                # (C, 2) m
    omega1: FloatArray                # (C,) rad/s
    completed: np.ndarray             # (C, S) bool
    wall_time_s: float = 0.0
    interrupted: bool = False
    executor: str = "serial"
    workers: int = 1
    task_count: int = 0
    extra: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def empty(cls, spec: SweepSpec, combos: list[dict[str, Any]], params: list[GuidewayParameters]) -> "SweepResult":
        c, s, p = len(combos), len(spec.speeds), len(spec.positions)
        nan = np.nan
        return cls(spec, combos, params, np.full((c, s, p, 2), nan), np.full((c, s, 2), nan),
                   np.full((c, s), nan), np.full((c, s), nan), np.full((c, 2), nan), np.full(c, nan),
                   np.zeros((c, s), dtype=bool))

    def add(self, r: TaskResult) -> None:
        """Store the result of one task."""
        idx = list(r.speed_index)
        self.at_positions[r.combo, idx] = r.at_positions
        self.peaks[r.combo, idx] = r.peaks
        self.dt[r.combo, idx] = r.dt
        self.steps[r.combo, idx] = r.steps
        self.static[r.combo] = r.static
        self.omega1[r.combo] = r.omega1
        self.completed[r.combo, idx] = True

    @property
    def impact_factor(self) -> FloatArray:
        """I(p) = R_d(p)/R_s − 1, (C, S, P, 2)."""
        return self.at_positions / self.static[:, None, None, :] - 1.0

    @property
    def impact_factor_peak(self) -> FloatArray:
        """max R_d / R_s − 1 over each run, (C, S, 2)."""
        return self.peaks / self.static[:, None, :] - 1.0

    @property
    def speed_parameter(self) -> FloatArray:
        """S = πv/(L ω₁), (C, S)."""
        speeds = np.asarray(self.spec.speeds, dtype=float)
        return np.array([speed_parameter(speeds, p.span_length, w) if np.isfinite(w) else np.full(speeds.size, np.nan)
                         for p, w in zip(self.params, self.omega1)]).reshape(len(self.params), speeds.size)

    def to_dict(self) -> dict[str, Any]:
        """The JSON document of the sweep (see :data:`LAYOUT`)."""
        spec = self.spec
        ifac, ipeak = self.impact_factor, self.impact_factor_peak
        varied = {k: list(v) for k, v in spec.varied}
        formulations = sorted({p.formulation for p in self.params})
        return {
            "command": "sweep",
            "complete": self.complete,
            "interrupted": self.interrupted,
            "runs": self.runs,
            "runs_planned": int(self.completed.size),
            "tasks": self.task_count,
            "wall_time_s": self.wall_time_s,
            "simulations_per_s": self.runs / self.wall_time_s if self.wall_time_s > 0 else None,
            "executor": self.executor,
            "workers": self.workers,
            "formulation": formulations[0] if len(formulations) == 1 else formulations,
            "time_step_rule": spec.time_step,
            "steps_per_span": spec.steps_per_span,
            "layout": LAYOUT,
            "speeds": list(spec.speeds),
            "speeds_km_h": [3.6 * v for v in spec.speeds],
            "positions": list(spec.positions),
            "varied": varied,
            "combos": self.combos,
            "fixed": dict(spec.overrides),
            "impact_factor_bridge": ifac[..., 0].tolist(),
            "impact_factor_rail": ifac[..., 1].tolist(),
            "bridge_mid_at_position_m": self.at_positions[..., 0].tolist(),
            "rail_mid_at_position_m": self.at_positions[..., 1].tolist(),
            "bridge_mid_peak_m": self.peaks[..., 0].tolist(),
            "rail_mid_peak_m": self.peaks[..., 1].tolist(),
            "impact_factor_peak_bridge": ipeak[..., 0].tolist(),
            "impact_factor_peak_rail": ipeak[..., 1].tolist(),
            "bridge_mid_static_m": self.static[:, 0].tolist(),
            "rail_mid_static_m": self.static[:, 1].tolist(),
            "omega1_rad_s": self.omega1.tolist(),
            "speed_parameter": self.speed_parameter.tolist(),
            "dt_s": self.dt.tolist(),
            "steps": [[None if not np.isfinite(s) else int(s) for s in row] for row in self.steps],
            "completed": self.completed.tolist(),
            **self.extra,
        }

    def rows(self) -> Iterable[dict[str, Any]]:
        """One flat record per (combination, speed, position), for CSV/Parquet."""
        ifac, ipeak, s_par = self.impact_factor, self.impact_factor_peak, self.speed_parameter
        for c, combo in enumerate(self.combos):
            for i, v in enumerate(self.spec.speeds):
                for j, p in enumerate(self.spec.positions):
                    yield {"combo": c, **combo, "speed_m_s": v, "speed_km_h": 3.6 * v,
                           "speed_parameter": s_par[c, i], "position": p, "dt_s": self.dt[c, i],
                           "steps": self.steps[c, i],
                           "bridge_mid_m": self.at_positions[c, i, j, 0], "rail_mid_m": self.at_positions[c, i, j, 1],
                           "impact_factor_bridge": ifac[c, i, j, 0], "impact_factor_rail": ifac[c, i, j, 1],
                           "bridge_mid_peak_m": self.peaks[c, i, 0], "rail_mid_peak_m": self.peaks[c, i, 1],
                           "impact_factor_peak_bridge": ipeak[c, i, 0], "impact_factor_peak_rail": ipeak[c, i, 1],
                           "completed": bool(self.completed[c, i])}


# --- executors --------------------------------------------------------------------------------


def _worker_init() -> None:
    """Worker processes leave Ctrl-C to the parent (which keeps the finished tasks)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _process_context() -> multiprocessing.context.BaseContext:
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("fork" if "fork" in methods else "spawn")


def default_workers() -> int:
    """All cores available to this process."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def run_sweep(spec: SweepSpec, executor: str = "local", workers: int | None = None,
              address: str | None = None, progress: Progress | None = None,
              task_runner: Callable[[Any], Any] | None = None) -> "SweepResult | VehicleSweepResult":
    """Run a sweep; Ctrl-C keeps the finished tasks (``interrupted`` is then True). With
    ``spec.vehicle``: :func:`run_vehicle_sweep` (a :class:`VehicleSweepResult`).

    Args:
        spec: what to sweep.
        executor: ``local`` (processes on this machine; inline if one worker or one task),
            ``serial`` (this process) or ``dask`` (a Dask distributed cluster).
        workers: processes (``local``) or LocalCluster workers (``dask`` without address);
            default: all cores.
        address: ``dask`` only: a running scheduler (e.g. ``tcp://127.0.0.1:8786``); None
            starts a LocalCluster on 127.0.0.1.
        progress: a progress bar counting runs.
        task_runner: the function run per task (default :func:`run_task`; tests substitute it).

    Raises:
        ConfigError: invalid parameters (checked for every combination before any run).
    """
    wall0 = time.perf_counter()
    if spec.vehicle is not None:
        return run_vehicle_sweep(spec, executor, workers, address, progress, task_runner)
    task_runner = run_task if task_runner is None else task_runner
    spec.validate()
    params = spec.combo_params()
    for p in params:
        structure_of(p)          # validates integrability (ConfigError) before any work is sent
    combos = spec.combos()
    _check_positions(spec, params)
    result = SweepResult.empty(spec, combos, params)
    tasks = make_tasks(spec, params)
    _run_tasks(tasks, result, executor, workers, address, task_runner, progress, wall0)
    return result


def _run_tasks(tasks: Sequence[Any], result: Any, executor: str, workers: int | None, address: str | None,
               task_runner: Callable[[Any], Any], progress: Any, wall0: float) -> None:
    """Run a sweep's ``tasks`` on ``executor``, each finished one added to ``result`` (and
    counted on ``progress``); the result's task count and wall time (from ``wall0``) set."""
    result.task_count = len(tasks)
    workers = default_workers() if workers is None else max(1, int(workers))

    def done(r: Any) -> None:
        result.add(r)
        if progress is not None:
            progress.update(len(r.speed_index))

    _execute(tasks, done, executor, workers, address, task_runner, result)
    result.wall_time_s = time.perf_counter() - wall0


def _execute(tasks: Sequence[Any], done: Callable[[Any], None], executor: str, workers: int, address: str | None,
             task_runner: Callable[[Any], Any], result: Any) -> None:
    """Run ``tasks`` with the executor, ``done`` on each result; sets ``result.executor``,
    ``.workers`` and, on Ctrl-C, ``.interrupted`` (the finished tasks are kept)."""
    tasks = list(tasks)
    try:
        if executor == "dask":
            result.executor, result.workers = "dask", workers
            _run_dask(tasks, done, workers, address, task_runner)
        elif executor == "local" and workers > 1 and len(tasks) > 1:
            result.executor, result.workers = "local", min(workers, len(tasks))
            _run_processes(tasks, done, result.workers, task_runner)
        elif executor in ("local", "serial"):
            result.executor, result.workers = ("serial" if executor == "serial" else "local"), 1
            for task in tasks:
                done(task_runner(task))
        else:
            raise ValueError(f"--executor: invalid value {executor!r}; allowed: local, serial, dask[=ADDRESS]")
    except KeyboardInterrupt:
        result.interrupted = True


def _check_positions(spec: SweepSpec, params: Sequence[GuidewayParameters]) -> None:
    for p in params:
        limit = 1.0 + p.load.length / p.span_length
        bad = [x for x in spec.positions if not (0.0 <= x <= limit + 1e-12)]
        if bad:
            raise ConfigError(f"--positions: invalid value {bad[0]!r}; allowed: load front positions vt/L in "
                              f"[0, {limit:g}] (1 + L_v/L, the load has left the span beyond)")


def _run_processes(tasks: list[SweepTask], done: Callable[[TaskResult], None], workers: int,
                   task_runner: Callable[[SweepTask], TaskResult]) -> None:
    pool = concurrent.futures.ProcessPoolExecutor(max_workers=workers, mp_context=_process_context(),
                                                  initializer=_worker_init)
    futures: list[concurrent.futures.Future[TaskResult]] = []
    try:
        futures = [pool.submit(task_runner, t) for t in tasks]
        for fut in concurrent.futures.as_completed(futures):
            done(fut.result())
    except KeyboardInterrupt:
        for fut in futures:
            fut.cancel()
        # Keep whatever had finished but was not yet collected.
        for fut in futures:
            if fut.done() and not fut.cancelled() and fut.exception() is None:
                try:
                    done(fut.result())
                except Exception:  # noqa: BLE001 - a partial result is best effort
                    pass
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown(wait=True)


def _run_dask(tasks: list[SweepTask], done: Callable[[TaskResult], None], workers: int,
              address: str | None, task_runner: Callable[[SweepTask], TaskResult]) -> None:
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise ConfigError("--executor dask: the 'distributed' package is not installed "
                          "(pip install 'maglev_guideway[dask]' or 'dask[distributed]')") from None
    cluster = None
    if address is None:
        cluster = LocalCluster(host="127.0.0.1", n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=None, worker_dashboard_address=None, silence_logs=40)
        client = Client(cluster)
    else:
        try:
            client = Client(address, timeout=DASK_CONNECT_TIMEOUT_S)
        except Exception as exc:  # noqa: BLE001 - refused, timed out, a bad address, not a scheduler
            raise ConfigError(f"--executor: cannot connect to the Dask scheduler at {address!r} within "
                              f"{DASK_CONNECT_TIMEOUT_S:g} s ({type(exc).__name__}: {exc}); allowed: the "
                              "address of a running scheduler, e.g. dask=tcp://HOST:8786") from None
    seen: set[int] = set()
    futures = []
    try:
        futures = client.map(task_runner, tasks, pure=False)
        index = {f.key: i for i, f in enumerate(futures)}
        for fut in as_completed(futures):
            done(fut.result())
            seen.add(index[fut.key])
    except KeyboardInterrupt:
        for i, fut in enumerate(futures):
            if i not in seen and fut.status == "finished":
                try:
                    done(fut.result())
                except Exception:  # noqa: BLE001
                    pass
        client.cancel(futures)
        raise
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


# --- the vehicle over the guideway (coupled runs) ----------------------------------------------

#: The figures of one coupled run in a vehicle sweep (:func:`vehicle_run_outputs`), each a
#: [combos][speeds] array of the JSON.
VEHICLE_OUTPUTS: tuple[str, ...] = (
    "gap_rms_m", "max_gap_deviation_m", "sperling_wz_vertical", "iso2631_wk_rms_m_s2",
    "sperling_wz_vertical_filter", "bridge_mid_peak_m", "rail_mid_peak_m", "status_ok", "steps",
    "speed_vs_real_time")

VEHICLE_LAYOUT = ("Arrays named [combos][speeds] are nested lists indexed by parameter combination c (the "
                  "row-major product of the --vary values in the order given, the last key varying fastest; "
                  "'combos' lists each combination's values) and vehicle speed i ('speeds', m/s). One coupled run "
                  "(strong coupling, the vehicle starting in steady levitation over the rail at t = 0) per entry: "
                  "gap_rms_m = the largest over the magnets of the rms of the gap "
                  "about its mean (m); max_gap_deviation_m = the largest |gap - nominal gap| over the run (m); "
                  "sperling_wz_vertical, sperling_wz_vertical_filter, iso2631_wk_rms_m_s2 (m/s^2) = the car body's "
                  "ride comfort from its floor accelerations, the largest over the floor points front, centre, rear "
                  "(and over the cars); null where a run did not finish.")


@dataclass(frozen=True)
class VehicleTask:
    """One coupled run of a vehicle sweep (picklable): a parameter combination at one speed."""

    combo: int
    speed_index: tuple[int, ...]
    speeds: tuple[float, ...]
    flat: tuple[tuple[str, Any], ...]
    vehicle: VehicleParams


@dataclass
class VehicleTaskResult:
    """The figures (:data:`VEHICLE_OUTPUTS`) of a :class:`VehicleTask`, arrays over its speeds."""

    combo: int
    speed_index: tuple[int, ...]
    values: dict[str, FloatArray]
    wall_time_s: float


def vehicle_run_outputs(result: CoupledResult) -> dict[str, float]:
    """The sweep's figures of one coupled run (:data:`VEHICLE_OUTPUTS`; NaN where the vehicle has no
    gaps or no car body)."""
    s = result.summary
    fs = 1.0 / float(s["dt"])
    out: dict[str, float] = {k: math.nan for k in VEHICLE_OUTPUTS}
    gaps = result.gap
    if gaps.shape[0] >= 2 and np.all(np.isfinite(gaps)):
        out["gap_rms_m"] = float(np.max(gap_rms(gaps)))
    if result.body and result.time.size >= 2:
        cars = [car_ride_comfort(b.floor_accelerations(), fs) for b in result.body]
        for key in ("sperling_wz_vertical", "sperling_wz_vertical_filter", "iso2631_wk_rms_m_s2"):
            out[key] = max(c[key] for c in cars)
    for key in ("max_gap_deviation_m", "bridge_mid_peak_m", "rail_mid_peak_m", "steps", "speed_vs_real_time"):
        out[key] = float(s[key])
    out["status_ok"] = float(bool(s["status_ok"]))
    return out


def run_vehicle_task(task: VehicleTask) -> VehicleTaskResult:
    """The coupled runs of one task (in any process)."""
    wall0 = time.perf_counter()
    params = from_flat(dict(task.flat))
    values = {k: np.full(len(task.speeds), np.nan) for k in VEHICLE_OUTPUTS}
    with blas_threads(1):
        for i, v in enumerate(task.speeds):
            result = run_coupled(params, replace(task.vehicle, speed=float(v)), start_on_rail=True)
            for key, value in vehicle_run_outputs(result).items():
                values[key][i] = value
    return VehicleTaskResult(task.combo, task.speed_index, values, time.perf_counter() - wall0)


@dataclass
class VehicleSweepResult(_Completion):
    """All results of a vehicle sweep; NaN where a run did not finish."""

    spec: SweepSpec
    combos: list[dict[str, Any]]
    params: list[GuidewayParameters]
    values: dict[str, FloatArray]     # name -> (C, S)
    completed: np.ndarray             # (C, S) bool
    wall_time_s: float = 0.0
    interrupted: bool = False
    executor: str = "serial"
    workers: int = 1
    task_count: int = 0

    def add(self, r: VehicleTaskResult) -> None:
        """Store the result of one task."""
        idx = list(r.speed_index)
        for key, value in r.values.items():
            self.values[key][r.combo, idx] = value
        self.completed[r.combo, idx] = True

    def to_dict(self) -> dict[str, Any]:
        """The JSON document of the sweep (see :data:`VEHICLE_LAYOUT`)."""
        spec = self.spec
        assert spec.vehicle is not None
        doc: dict[str, Any] = {
            "command": "sweep", "mode": "vehicle", "complete": self.complete, "interrupted": self.interrupted,
            "runs": self.runs, "runs_planned": int(self.completed.size), "tasks": self.task_count,
            "wall_time_s": self.wall_time_s,
            "simulations_per_s": self.runs / self.wall_time_s if self.wall_time_s > 0 else None,
            "executor": self.executor, "workers": self.workers, "controller": spec.vehicle.controller,
            "coupling": "strong", "layout": VEHICLE_LAYOUT, "speeds": list(spec.speeds),
            "speeds_km_h": [3.6 * v for v in spec.speeds], "varied": {k: list(v) for k, v in spec.varied},
            "combos": self.combos, "fixed": dict(spec.overrides),
        }
        for key in VEHICLE_OUTPUTS:
            a = self.values[key]
            if key == "status_ok":
                doc[key] = [[None if not c else bool(v) for v, c in zip(row, done)]
                            for row, done in zip(a, self.completed)]
            elif key == "steps":
                doc[key] = [[None if not np.isfinite(v) else int(v) for v in row] for row in a]
            else:
                doc[key] = a.tolist()
        doc["completed"] = self.completed.tolist()
        return doc

    def rows(self) -> Iterable[dict[str, Any]]:
        """One flat record per (combination, speed), for CSV/Parquet."""
        for c, combo in enumerate(self.combos):
            for i, v in enumerate(self.spec.speeds):
                yield {"combo": c, **combo, "speed_m_s": v, "speed_km_h": 3.6 * v,
                       **{k: self.values[k][c, i] for k in VEHICLE_OUTPUTS}, "completed": bool(self.completed[c, i])}


def run_vehicle_sweep(spec: SweepSpec, executor: str = "local", workers: int | None = None,
                      address: str | None = None, progress: Progress | None = None,
                      task_runner: Callable[[VehicleTask], VehicleTaskResult] | None = None) -> VehicleSweepResult:
    """The sweep of ``spec.vehicle`` over the guideway: one coupled run per combination and speed
    (arguments as :func:`run_sweep`; ``task_runner`` default :func:`run_vehicle_task`).

    Raises:
        ConfigError: invalid parameters (every combination checked before any run: the coupled
            run needs ``integrator.method: exact``).
    """
    wall0 = time.perf_counter()
    assert spec.vehicle is not None
    task_runner = run_vehicle_task if task_runner is None else task_runner
    spec.validate()
    params = spec.combo_params()
    for p in params:
        if p.integrator != "exact":
            raise ConfigError(f"integrator.method: invalid value {p.integrator!r} for a sweep with a vehicle (the "
                              "coupled run needs the exact discretisation); allowed: exact")
    combos = spec.combos()
    shape = (len(combos), len(spec.speeds))
    result = VehicleSweepResult(spec, combos, params, {k: np.full(shape, np.nan) for k in VEHICLE_OUTPUTS},
                                np.zeros(shape, dtype=bool))
    tasks = [VehicleTask(c, (i,), (float(v),), tuple(sorted(to_flat(p).items())), spec.vehicle)
             for c, p in enumerate(params) for i, v in enumerate(spec.speeds)]
    _run_tasks(tasks, result, executor, workers, address, task_runner, progress, wall0)
    return result


def plot_vehicle_sweep(result: VehicleSweepResult, path: Path, max_combos: int = 8) -> Path:
    """Ride comfort and gap figures against speed, one line per parameter combination (the first
    ``max_combos``): Sperling's Wz, the ISO 2631-1 Wk rms, the gap rms and largest deviation."""
    from ..plotting import new_figure, save

    n = min(len(result.combos), max_combos)
    fig, axes = new_figure(2, 2, figsize=(11, 7.4), squeeze=False, sharex=True)
    speeds = np.asarray(result.spec.speeds, dtype=float)
    order = np.argsort(speeds)
    kmh = 3.6 * speeds[order]
    panels = (("sperling_wz_vertical", 1.0, "Sperling Wz (vertical)"),
              ("iso2631_wk_rms_m_s2", 1.0, "ISO 2631-1 Wk rms a_w (m/s²)"),
              ("gap_rms_m", 1e3, "gap rms about its mean (mm)"),
              ("max_gap_deviation_m", 1e3, "largest gap deviation (mm)"))
    for ax, (key, scale, label) in zip(axes.ravel(), panels):
        for c in range(n):
            combo = ", ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}"
                              for k, v in result.combos[c].items())
            ax.plot(kmh, result.values[key][c, order] * scale, marker="." if len(order) < 40 else None,
                    label=combo or None)
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("vehicle speed (km/h)")
    if n and result.combos[0]:
        axes[0, 0].legend(fontsize=7)
    assert result.spec.vehicle is not None
    title = (f"sweep: {result.spec.vehicle.controller} vehicle over the guideway, {result.runs} coupled runs of "
             f"{result.completed.size}")
    fixed = ", ".join(f"{k}={v}" for k, v in result.spec.overrides if str(k).startswith("irregularity."))
    if fixed:
        title += f"\n{fixed}"
    if len(result.combos) > n:
        title += f" (first {n} of {len(result.combos)} combinations shown)"
    if not result.complete:
        title += " — INCOMPLETE (interrupted)"
    fig.suptitle(title, fontsize=10)
    return save(fig, path, dpi=110, tight_layout=True)


# --- outputs ----------------------------------------------------------------------------------


def write_outputs(result: "SweepResult | VehicleSweepResult", out: Path) -> list[Path]:
    """Write ``sweep.json``, ``sweep.csv`` (and ``sweep.parquet`` if pyarrow is importable) and
    ``sweep.png`` into ``out``; returns the files written."""
    out.mkdir(parents=True, exist_ok=True)
    files = []
    doc = finite_json(result.to_dict())
    (out / "sweep.json").write_text(json.dumps(doc, indent=1) + "\n")
    files.append(out / "sweep.json")
    rows = list(result.rows())
    with open(out / "sweep.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0].keys()) if rows else ["combo"])
        writer.writeheader()
        for row in rows:
            writer.writerow({k: ("" if isinstance(v, float) and not math.isfinite(v) else v) for k, v in row.items()})
    files.append(out / "sweep.csv")
    try:
        import pyarrow as pa  # type: ignore[import-not-found]
        import pyarrow.parquet as pq  # type: ignore[import-not-found]
    except ImportError:
        pa = None
    if pa is not None and rows:
        table = pa.Table.from_pylist(rows)
        pq.write_table(table, out / "sweep.parquet")
        files.append(out / "sweep.parquet")
    if isinstance(result, VehicleSweepResult):
        files.append(plot_vehicle_sweep(result, out / "sweep.png"))
    else:
        files.append(plot_sweep(result, out / "sweep.png"))
    return files


def plot_sweep(result: SweepResult, path: Path, max_combos: int = 4) -> Path:
    """Impact factor against S per load position, bridge and rail side by side.

    One row of panels per parameter combination (the first ``max_combos``).
    """
    from ..plotting import new_figure, save

    n = min(len(result.combos), max_combos)
    fig, axes = new_figure(n, 2, figsize=(11, 3.6 * n + 0.6), squeeze=False, sharex="row")
    s_par = result.speed_parameter
    order = np.argsort(np.asarray(result.spec.speeds))
    ifac = result.impact_factor
    for c in range(n):
        for d, deck in enumerate(("bridge", "rail")):
            ax = axes[c, d]
            for j, p in enumerate(result.spec.positions):
                ax.plot(s_par[c, order], ifac[c, order, j, d], marker="." if len(order) < 40 else None,
                        label=f"vt/L = {p:g}")
            ax.axhline(0.0, color="0.6", lw=0.8)
            combo = ", ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}" for k, v in result.combos[c].items())
            ax.set_title(f"{deck} midspan" + (f" — {combo}" if combo else ""), fontsize=9)
            ax.set_xlabel("speed parameter S = πv/(L ω₁)")
            ax.set_ylabel("impact factor I = R_d/R_s − 1")
            ax.grid(True, alpha=0.3)
            if c == 0 and d == 0:
                ax.legend(fontsize=8)
    title = f"sweep: {result.runs} runs of {result.completed.size}"
    if len(result.combos) > n:
        title += f" (first {n} of {len(result.combos)} parameter combinations shown)"
    if not result.complete:
        title += " — INCOMPLETE (interrupted)"
    fig.suptitle(title, fontsize=10)
    return save(fig, path, dpi=110, tight_layout=True)
