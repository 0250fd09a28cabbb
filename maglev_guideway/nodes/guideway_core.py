"""The ROS-free core of ``guideway_node``: input validation and a thin stepping/readout wrapper.

No physics lives here: the guideway is the model's line of spans (:mod:`maglev_guideway.model.line`,
docs/viaduct.md): stepping is ``step(patches)`` of the line's stepper
(:func:`~maglev_guideway.model.line.stepper_of_line`: the span's own stepper for one span, the
block stepper of the spans that move for several), every readout is a row matrix of the model
over the line (:meth:`~maglev_guideway.model.line.GuidewayLine.rows`) applied to the state, and
the rail under the magnets is the model's composition of deflection and irregularity
(:mod:`maglev_guideway.model.rail`). Positions run from the start of span 1 over [0, S·L]. This
module only decides *which* loads are applied and *where* the state is read, so that it can be
tested without DDS.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Sequence

import numpy as np
from numpy.typing import NDArray

from ..model import GuidewayParameters, LinearGuideway, LoadPatches, Stepper, check_integrable
from ..model.interface import RailPrediction
from ..model.line import GuidewayLine, LineRows, LineStepper, build_segment, footprint_patches, stepper_of_line
from ..model.rail import RailUnderMagnets, rail_under_magnets

FloatArray = NDArray[np.float64]

#: Rejection reasons (diagnostics keys ``rejected.<reason>``), in the order they are checked.
REJECT_REASONS: tuple[str, ...] = (
    "too_many_magnets", "length_mismatch", "empty_name", "duplicate_name", "non_finite",
    "position_limit", "speed_limit", "force_limit", "stamp_order", "stamp_ahead", "names_mismatch",
    "plan_length",
)


@dataclass(frozen=True)
class Limits:
    """Physical limits of accepted loads (each per magnet; see ``limits.*`` parameters)."""

    max_force: float = 1.0e7      #: N, |effort|
    max_speed: float = 500.0      #: m/s, |velocity|
    max_position: float = 1.0e5   #: m, |position|
    max_magnets: int = 1000       #: magnets per message


@dataclass(frozen=True)
class MagnetSet:
    """Validated loads of one message (arrays of equal length P; P = 0 means no load)."""

    names: tuple[str, ...]
    position: FloatArray   #: m, magnet centres at the stamp
    velocity: FloatArray   #: m/s
    force: FloatArray      #: N, downward positive

    @property
    def count(self) -> int:
        """Number of magnets P."""
        return len(self.names)

    def advanced(self, seconds: float) -> "MagnetSet":
        """The same magnets ``seconds`` later (positions moved at their speeds, forces held)."""
        if seconds == 0.0:
            return self
        return MagnetSet(self.names, self.position + self.velocity * seconds, self.velocity, self.force)

    def patches(self, length: float) -> LoadPatches:
        """Uniform patches of ``length`` (m) carrying each magnet's total force."""
        if not self.names:
            return LoadPatches.none()
        return footprint_patches(self.position, self.velocity, self.force, length)


NO_MAGNETS = MagnetSet((), np.zeros(0), np.zeros(0), np.zeros(0))


def validate_loads(names: Sequence[str], position: Sequence[float], velocity: Sequence[float],
                   effort: Sequence[float], limits: Limits) -> tuple[MagnetSet | None, str, str]:
    """Check one ``vehicle/magnet_loads`` message.

    Returns:
        ``(magnets, "", "")`` when valid, else ``(None, reason, text)`` with ``reason`` one of
        :data:`REJECT_REASONS` and a human-readable ``text``.
    """
    n = len(names)
    if n > limits.max_magnets:
        return None, "too_many_magnets", f"{n} magnets > limits.max_magnets = {limits.max_magnets}"
    sizes = (len(position), len(velocity), len(effort))
    if sizes != (n, n, n):
        return None, "length_mismatch", (f"array lengths differ: name {n}, position {sizes[0]}, "
                                         f"velocity {sizes[1]}, effort {sizes[2]}")
    if not all(map(str.strip, names)):
        i = next(k for k, name in enumerate(names) if not name.strip())
        return None, "empty_name", f"name[{i}] is empty"
    if n > 1 and len(set(names)) != n:
        seen: set[str] = set()
        dup = next(x for x in names if x in seen or seen.add(x))  # type: ignore[func-returns-value]
        return None, "duplicate_name", f"magnet name {dup!r} appears more than once"
    x, v, f = np.asarray(position, dtype=float), np.asarray(velocity, dtype=float), np.asarray(effort, dtype=float)
    if n:
        # The common case in a few builtins on floats (cheaper than numpy for a few magnets): the
        # sum is finite only if every value is; then each peak against its bound. Only a failure
        # looks for which check failed, in the order of REJECT_REASONS.
        xs, vs, fs = x.tolist(), v.tolist(), f.tolist()
        if not (math.isfinite(sum(xs) + sum(vs) + sum(fs)) and max(map(abs, xs)) <= limits.max_position
                and max(map(abs, vs)) <= limits.max_speed and max(map(abs, fs)) <= limits.max_force):
            return (None, *_out_of_range(np.array((x, v, f)), limits))
    return MagnetSet(tuple(names), x, v, f), "", ""


def validate_plan(names: Sequence[str], effort: Sequence[float], request: Sequence[str], horizon: int,
                  limits: Limits) -> tuple[FloatArray | None, str, str]:
    """Check one ``vehicle/load_plan`` answering a request for the magnets ``request`` with a
    forecast of ``horizon`` steps (its stamp is the node's to check).

    Returns:
        ``(forces, "", "")`` when valid, ``forces`` (h, n) N: row j − 1 the magnets' forces at
        t_{k+j}; else ``(None, reason, text)`` with ``reason`` one of :data:`REJECT_REASONS`.
    """
    n = len(request)
    if tuple(names) != tuple(request):
        return None, "names_mismatch", (f"a load plan must name the magnets of the request {list(request)} in "
                                        f"their order, not {list(names)}")
    f = np.asarray(effort, dtype=float)
    rows = f.size // n if n else 0
    if not (f.size == rows * n and 1 <= rows <= horizon):
        return None, "plan_length", (f"effort has {f.size} values; allowed: h x {n} (a row of the {n} magnets' "
                                     f"forces per step) with 1 <= h <= {horizon}, the forecast's horizon")
    if not (np.isfinite(f).all() and float(np.abs(f).max()) <= limits.max_force):
        zero = np.zeros_like(f)           # the effort row of the loads' own check (no positions, speeds)
        return (None, *_out_of_range(np.array((zero, zero, f)), limits))
    return f.reshape(rows, n), "", ""


def _out_of_range(data: FloatArray, limits: Limits) -> tuple[str, str]:
    """(reason, text) for loads (rows position, velocity, effort) that are not finite or beyond a limit."""
    if not np.isfinite(data).all():
        row, i = (int(a[0]) for a in np.nonzero(~np.isfinite(data)))
        label = ("position", "velocity", "effort")[row]
        return "non_finite", f"{label}[{i}] = {float(data[row, i])!r} is not finite"
    checks = (("position_limit", "position", 0, limits.max_position, "m", "limits.max_position"),
              ("speed_limit", "velocity", 1, limits.max_speed, "m/s", "limits.max_speed"),
              ("force_limit", "effort", 2, limits.max_force, "N", "limits.max_force"))
    for reason, label, row, bound, unit, key in checks:
        i = int(np.argmax(np.abs(data[row])))
        if abs(data[row, i]) > bound:
            return reason, f"|{label}[{i}]| = {abs(data[row, i]):g} {unit} > {key} = {bound:g} {unit}"
    raise AssertionError("loads within every limit were reported out of range")


class ProbePeaks:
    """The largest and the smallest value of every probe over a run and when (s): the node
    summary's probe peaks, tracked every step. Vectorised over the probes (the 200 probes of a
    100-span line are a few numpy calls a step, not a Python loop); a probe that is dropped
    (``probes.positions`` changed) keeps its peaks, and one that comes back continues them."""

    def __init__(self) -> None:
        self._kept: dict[str, list[float]] = {}          # peaks of probes not tracked now
        self._names: tuple[str, ...] = ()
        self._peaks = np.zeros((4, 0))                   # max, t of max, min, t of min (per probe)

    def track(self, names: Sequence[str], values: FloatArray, t: float) -> None:
        """Fold in ``values`` (one per name) at time ``t`` (s)."""
        if names != self._names:
            self._start(tuple(names))
        p = self._peaks
        up = values > p[0]
        np.copyto(p[0], values, where=up)
        np.copyto(p[1], t, where=up)
        down = values < p[2]
        np.copyto(p[2], values, where=down)
        np.copyto(p[3], t, where=down)

    def _start(self, names: tuple[str, ...]) -> None:
        """Track ``names`` from now on: each from its kept peaks, or from its first value."""
        self._kept.update(self._tracked())
        self._names = names
        start = [self._kept.pop(n, [-math.inf, math.nan, math.inf, math.nan]) for n in names]
        self._peaks = np.array(start, dtype=float).reshape(len(names), 4).T.copy()

    def _tracked(self) -> dict[str, list[float]]:
        return {n: self._peaks[:, j].tolist() for j, n in enumerate(self._names) if math.isfinite(self._peaks[0, j])}

    def items(self) -> list[tuple[str, list[float]]]:
        """(name, [max, t of max, min, t of min]) of every probe seen."""
        return list({**self._kept, **self._tracked()}.items())

    def clear(self) -> None:
        """Forget every peak (a reset)."""
        self._kept.clear()
        self._names = ()
        self._peaks = np.zeros((4, 0))


class GuidewaySim:
    """The model's stepper over the line of spans with the readouts the node publishes.

    Args:
        params: validated model parameters (``config/guideway.yaml``; ``spans``,
            ``rail.continuity``: the line).
        probe_positions: x (m, from the start of span 1, on [0, S·L]) of the probes; None:
            every span's midspan (:meth:`~maglev_guideway.model.line.GuidewayLine.midspans`).
        profile_points: points of the deflected shapes per span.
    """

    def __init__(self, params: GuidewayParameters, probe_positions: Sequence[float] | None = None,
                 profile_points: int = 49) -> None:
        self.params = params
        #: the line of spans (where a load, a magnet or a probe is)
        self.line = GuidewayLine.of(params)
        #: the model of one segment (a span; the whole line for a continuous rail)
        self.guideway: LinearGuideway = build_segment(params)
        check_integrable(self.guideway)
        #: the span's own stepper (one span: q of shape (n_dof,)) or the line's block stepper
        #: (several: q of shape (segments, n_dof))
        self.stepper: Stepper | LineStepper = stepper_of_line(params, self.guideway)
        self.dt = float(params.dt)
        self.magnet_length = float(params.load.length)
        self.span = float(params.span_length)
        self.k = 0
        #: the rail readout under the magnets (deflection + irregularity) and, with the exact
        #: stepper, the strong coupling's rail prediction and step (:mod:`maglev_guideway.model.rail`)
        self.interface: RailUnderMagnets = rail_under_magnets(params, self.stepper, self.magnet_length)
        #: u(x), the guideway irregularity (None: the smooth rail, ``irregularity.type: none``)
        self.irregularity = self.interface.profile
        self.set_probes(probe_positions)
        self.set_profile_points(profile_points)

    # ------------------------------------------------------------------ configuration
    def set_probes(self, positions: Sequence[float] | None) -> None:
        """Probe rows for bridge then rail at each position (m over the line; None: every span's
        midspan); names ``bridge@12.000``.

        With an irregularity u(x) two more entries per position follow: ``irregularity@x``
        (u(x); fixed in space, so its rates are 0) and ``rail_position@x`` (rail deflection +
        u(x), the rail's position; rates those of the deflection)."""
        xs = self.line.midspans().tolist() if positions is None else [float(x) for x in positions]
        #: m, the probe positions (bridge and rail at each)
        self.probe_positions = tuple(xs)
        decks = ("bridge", "rail") + (("irregularity", "rail_position") if self.irregularity is not None else ())
        self.probe_names = tuple(f"{deck}@{x:.3f}" for deck in decks for x in xs)
        self._probe_rows: LineRows = LineRows.stack([self.line.rows(self.guideway, deck, xs)
                                                     for deck in ("bridge", "rail")])
        self._probe_u = None if self.irregularity is None else np.asarray(self.irregularity.value(xs), dtype=float)

    def set_profile_points(self, points: int) -> None:
        """Rows of the deflected shapes at ``points`` equally spaced x per span over the whole line
        (:meth:`~maglev_guideway.model.line.GuidewayLine.profile_rows`; jointed spans: a joint
        twice, once as each span's end) and u there."""
        self._profile_rows = {deck: self.line.profile_rows(self.guideway, deck, points) for deck in ("bridge", "rail")}
        #: m, the profile's x over the line (from the start of span 1)
        self.profile_x = self._profile_rows["rail"].x
        #: u(x) (m) at :attr:`profile_x`, or None for the smooth rail (fixed in space: computed once)
        self.profile_irregularity = (None if self.irregularity is None
                                     else np.asarray(self.irregularity.value(self.profile_x), dtype=float))

    # ------------------------------------------------------------------ time
    @property
    def time(self) -> float:
        """Sim time t_k = k dt (s)."""
        return self.k * self.dt

    def reset(self) -> None:
        """Back to rest at t = 0."""
        self.stepper.reset(0.0)
        self.k = 0

    def step(self, magnets: MagnetSet) -> None:
        """Integrate t_k -> t_{k+1} under ``magnets`` (positions at t_k; they move at their speed)."""
        self.stepper.step(magnets.patches(self.magnet_length))
        self.k += 1

    def predict(self, magnets: MagnetSet) -> RailPrediction:
        """The rail prediction of the coming step for ``magnets`` at the current time holding
        their force (strong coupling; the exact stepper only, else ValueError naming
        ``integrator.method``)."""
        return self.interface.predict(magnets.position, magnets.velocity, magnets.force)

    def step_strong(self, magnets: MagnetSet, end_force: FloatArray) -> MagnetSet:
        """Integrate t_k -> t_{k+1} with ``magnets`` (positions and force at t_k) and the end force
        ``end_force`` (N) at their positions at t_{k+1}, linear in between; return the magnets at
        t_{k+1} (positions moved at their speed, the end force)."""
        self.interface.step_strong(magnets.position, magnets.velocity, magnets.force, end_force)
        self.k += 1
        return replace(magnets.advanced(self.dt), force=np.asarray(end_force, dtype=float))

    # ------------------------------------------------------------------ readouts
    def rail_at(self, magnets: MagnetSet) -> tuple[FloatArray, FloatArray]:
        """Rail position under each magnet (m), averaged over its footprint, and its rate (m/s).

        ``magnets`` are at the current time. The position is deflection + irregularity
        (:class:`maglev_guideway.model.rail.RailUnderMagnets`, the package's one readout: the
        monolithic coupled run and the replay read the rail the same way). The guideway beyond
        the line is rigid (as for the loads), so the deflection's mean is the on-line integral
        over the full footprint length l (a footprint over a joint: the sum of each span's part),
        and a footprint wholly off the line reads 0 deflection; the rate is the total derivative
        as the footprint moves with the magnet, the transport terms of deflection and
        irregularity (v·dū/dx) included.
        """
        if magnets.count == 0:
            return np.zeros(0), np.zeros(0)
        return self.interface.rail(magnets.position, magnets.velocity)

    def probe_deflections(self) -> FloatArray:
        """Deflection (m) at the probes, bridge rows first (the first of :meth:`probes`)."""
        z = self._probe_rows.apply(self.stepper.q)
        return z if self._probe_u is None else self._with_irregularity(z, self._probe_u)

    def probes(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(deflection m, velocity m/s, acceleration m/s²) at the probes, bridge rows first
        (then, with an irregularity, ``irregularity@x`` and ``rail_position@x``: see :meth:`set_probes`)."""
        rows = self._probe_rows
        if rows.x.size == 0:
            empty = np.zeros(0)
            return empty, empty, empty
        qddot = self.stepper.acceleration()
        z, v, a = rows.apply(self.stepper.q), rows.apply(self.stepper.qdot), rows.apply(qddot)
        u = self._probe_u
        if u is None:
            return z, v, a
        zero = np.zeros_like(u)
        return self._with_irregularity(z, u), self._with_irregularity(v, zero), self._with_irregularity(a, zero)

    @staticmethod
    def _with_irregularity(deck_values: FloatArray, u: FloatArray) -> FloatArray:
        """[bridge; rail] values -> [bridge; rail; u; rail + u] (u: the irregularity's value or rate)."""
        rail = deck_values[u.size:]
        return np.concatenate([deck_values, u, rail + u])

    def profile(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(x m, rail deflection m, bridge deflection m) along the line, downward positive (the
        irregularity there: :attr:`profile_irregularity`; the rail's position is their sum)."""
        q = self.stepper.q
        return self.profile_x, self._profile_rows["rail"].apply(q), self._profile_rows["bridge"].apply(q)
