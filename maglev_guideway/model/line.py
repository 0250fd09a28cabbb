"""A guideway line: identical spans in a row along x, and its model stepped as one.

Wang et al. (J. Sound Vib. 305 (2007) 621–640) model one span: a free–free rail on a
distributed sleeper spring on a simply supported bridge of length L, between rigid grounds. A
viaduct is S such spans in a row. x runs from the start of span 1 (m); span i = 1..S occupies
[(i−1)L, iL] and the line [0, SL]. Beyond the first and the last span the ground is rigid: it
carries a load straight to the ground and does not deflect (S = 1 is the paper's case).

``rail.continuity``:

- ``jointed`` (default): every span is the paper's model with its own free–free rail, jointed at
  the piers, so the spans are independent. The model is built once, for one *segment* (a span,
  [0, L]); the line's state is S copies of that segment's state, W = [w_1 … w_S],
  w_i = [q_i; q̇_i].
- ``continuous``: one rail over every span, on the sleeper layer, over simply supported bridges
  (``model.continuous``, ``build_continuous_guideway``): one segment over [0, SL].

Loads (the one conversion, :meth:`GuidewayLine.local_patches`). A uniform patch [a, b] acts on
segment j (offset x_j = j·L_seg) through its local edges [a − x_j, b − x_j], which the segment's
model clips to [0, L_seg] (Eq. 3 per span). A footprint straddling a joint thus loads both
spans, each with its on-span part: the parts sum to the whole force. The magnets' footprints are
patches of their force over the footprint length l (:func:`footprint_patches`).

Stepping (:class:`LineStepper`). With the exact integrator all segments share one exact
first-order-hold discretisation (:class:`~.integrators.ExactDiscretisation`), so a step is

    W_{k+1} = Φ W_k + Γ0 F_k + Γ1 F_{k+1}

with F the generalised forces of each segment (zero on a segment no load touches): one matrix
product over the columns of the segments that move (the line's matrices are block diagonal;
no dense matrix of the whole line is formed). A segment never loaded is exactly at rest and is
not stepped. With ``rest_tolerance`` ε > 0 (m) a segment that carries no load and whose bound
Σ_n a_n (|q_n| + dt |q̇_n|) ≤ ε, a_n = max_x |φ_n(x)| over both decks (sampled at 257 points),
is set to rest and leaves the product; it then bounds the deflection and its change over a step
that are dropped. ε = 0 (default) is exact. The other integrators step one stepper per loaded
segment.

Readout (:class:`LineInterface`). The rail under a magnet is the sum, over the segments its
footprint touches, of each segment's readout (:class:`~.interface.InterfaceJacobian`: the mean
over the full footprint length l of the on-segment part, the transport term of the edges inside
the segment); the readout, the rail prediction and the interface Jacobian S, S' are linear in
the state and in the forces, so the sums are exact. A line of one segment is the segment's own
stepper and interface, unchanged. Per step (the monolithic run of a train: its 30 magnets over
two or three spans), where the guideway kernels are built the interface calls each touched
segment's compiled readout, prediction and load features itself (the kernels of
InterfaceJacobian, on that segment's state: the same doubles), hands the step's features to the
block product in one array (:meth:`LineStepper.advance_features`), and keeps which segments each
footprint touches until one crosses a joint.

What the guideway node's core, the monolithic coupled run and replay call:
``stepper_of_line(params)`` (the segment's own stepper for a line of one segment, the paper's
case as it always ran; else a :class:`LineStepper`: ``step(patches)``, ``step_ramp``,
``reset(t)``, ``q``/``qdot``/``acceleration()`` as (segments, n_dof)),
``rail_under_magnets(params, stepper, l)`` (:mod:`.rail`: the
:class:`~.interface.InterfaceJacobian` of one segment or a :class:`LineInterface` — ``rail``,
``predict``, ``step_strong``, ``readout_rows`` over the line — plus the irregularity), and
``GuidewayLine.rows(segment_model, deck, x).apply(stepper.q)`` / ``profile_rows`` for probes and
the profile (docs/viaduct.md).

SI units; deflections positive downward.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..records import frozen_record
from . import kernels
from .formulations import build_guideway
from .integrators import ExactDiscretisation, ExactStepper, Stepper, make_stepper
from .interface import InterfaceJacobian, RailPrediction
from .loads import LoadPatches
from .parameters import RAIL_CONTINUITIES, ConfigError, GuidewayParameters
from .structure import DECKS, Deck, FloatArray, LinearGuideway, loaded_coordinates

IntArray = NDArray[np.intp]

__all__ = ["GuidewayLine", "LineInterface", "LineRows", "LineStepper", "build_segment", "footprint_patches",
           "line_stepper", "stepper_of_line"]


def footprint_patches(position: ArrayLike, speed: ArrayLike, force: ArrayLike, length: float) -> LoadPatches:
    """The magnets' loads as uniform patches: force (N, downward +) over a footprint of ``length``
    (m) centred at each ``position`` (m, from the start of span 1), moving at ``speed`` (m/s)."""
    x = np.ascontiguousarray(position, dtype=float).reshape(-1)
    v, f = _like(speed, x), _like(force, x)
    return LoadPatches(x, np.full(x.size, float(length)), f / float(length), v)


def _like(values: ArrayLike, x: FloatArray) -> FloatArray:
    """``values`` as a contiguous float64 vector of x's length (a scalar broadcast)."""
    a = np.asarray(values, dtype=float)
    if a.shape != x.shape:
        a = np.full(x.shape, a) if a.ndim == 0 else a.reshape(x.shape)
    return np.ascontiguousarray(a)


@dataclass(frozen=True)
class LineRows:
    """Readout rows at fixed points of a line: value_p = rows_p · q_{segment_p} (zero rows off the line).

    Attributes:
        x: m, the points (from the start of span 1).
        segment: the segment each point reads (P,).
        rows: rows acting on that segment's q (P, n_dof).
    """

    x: FloatArray
    segment: IntArray
    rows: FloatArray

    def apply(self, q: FloatArray) -> FloatArray:
        """Values (P,) for the segments' coordinates ``q``: (segments, n_dof), e.g. ``LineStepper.q``,
        or (n_dof,), the one segment's (the stepper of :func:`stepper_of_line` for a line of one
        segment: then ``rows @ q``, the single span's readout as it always was).

        Points that share their row (the same local x and deck on several spans: every span's
        midspan, the profile) are read as one product of every segment's q with the distinct
        rows, then picked per point (:attr:`shared`): two numpy calls for any number of points."""
        if q.ndim == 1:
            return self.rows @ q
        shared = self.shared
        if shared is not None:
            return (q @ shared[0])[self.segment, shared[1]]
        return np.einsum("pn,pn->p", self.rows, q[self.segment])

    def history(self, q: FloatArray) -> FloatArray:
        """Values (T, P) for a history of coordinates ``q``: (T, segments, n_dof), or (T, n_dof)
        for a line of one segment (``q @ rows.T``)."""
        if q.ndim == 2:
            return q @ self.rows.T
        shared = self.shared
        if shared is not None:
            return (q @ shared[0])[:, self.segment, shared[1]]
        return np.einsum("pn,tpn->tp", self.rows, q[:, self.segment])

    @functools.cached_property
    def shared(self) -> tuple[FloatArray, IntArray] | None:
        """(Uᵀ, class of each point): the distinct rows U (u, n_dof) and which one each point
        reads, where reading through them is cheaper (u × segments ≤ 4 P: the product q Uᵀ
        costs no more than four gathers of the points' rows); None otherwise."""
        if self.x.size == 0:
            return None
        unique, inverse = np.unique(self.rows, axis=0, return_inverse=True)
        if unique.shape[0] * (int(self.segment.max()) + 1) > 4 * self.x.size:
            return None
        return np.ascontiguousarray(unique.T), np.asarray(inverse, dtype=np.intp).ravel()

    @staticmethod
    def stack(parts: "Sequence[LineRows]") -> "LineRows":
        """The rows of several readouts one after another (one :meth:`apply` for all)."""
        return LineRows(np.concatenate([r.x for r in parts]), np.concatenate([r.segment for r in parts]),
                        np.vstack([r.rows for r in parts]))


@dataclass(frozen=True)
class GuidewayLine:
    """The spans of a guideway line and where things are on it.

    Attributes:
        spans: S, identical spans from x = 0 (key ``spans``).
        span_length: L (m).
        continuity: ``jointed`` or ``continuous`` (key ``rail.continuity``).
    """

    spans: int = 1
    span_length: float = 24.0
    continuity: str = "jointed"

    def __post_init__(self) -> None:
        if isinstance(self.spans, bool) or not isinstance(self.spans, (int, np.integer)) or self.spans < 1:
            raise ConfigError(f"spans: invalid value {self.spans!r}; allowed: an integer >= 1")
        if not (isinstance(self.span_length, (int, float)) and math.isfinite(self.span_length)
                and self.span_length > 0.0):
            raise ConfigError(f"span_length: invalid value {self.span_length!r} m; allowed: > 0 m")
        if self.continuity not in RAIL_CONTINUITIES:
            raise ConfigError(f"rail.continuity: invalid value {self.continuity!r}; allowed: "
                              f"{', '.join(RAIL_CONTINUITIES)}")

    @classmethod
    def of(cls, params: GuidewayParameters) -> "GuidewayLine":
        """The line of ``params`` (``spans``, ``span_length``, ``rail.continuity``)."""
        return cls(int(params.spans), float(params.span_length), params.rail_continuity)

    # ------------------------------------------------------------------ geometry
    # (cached: they are read in every real-time step, and a property is not free)
    @functools.cached_property
    def length(self) -> float:
        """S·L (m)."""
        return self.spans * self.span_length

    @functools.cached_property
    def jointed(self) -> bool:
        """True when every span has its own rail (the spans are independent)."""
        return self.continuity == "jointed"

    @functools.cached_property
    def segments(self) -> int:
        """Copies of the model that make the line: S (jointed) or 1 (continuous)."""
        return self.spans if self.jointed else 1

    @functools.cached_property
    def segment_length(self) -> float:
        """Length of one segment's model (m): L (jointed) or S·L (continuous)."""
        return self.span_length if self.jointed else self.length

    def midspans(self) -> FloatArray:
        """x (m) of every span's midspan, (i − ½)L, i = 1..S: the default probes."""
        return (np.arange(self.spans) + 0.5) * self.span_length

    def locate(self, x: ArrayLike) -> tuple[IntArray, FloatArray]:
        """(span index i = 0..S−1, local x − iL) of positions x (m from the start of span 1).

        A position on a joint belongs to the span that starts there (the line's end to the last
        span); a position off the line gets the first or last span and a local x outside [0, L]
        (:meth:`on_line` tells)."""
        return self._place(x, self.span_length, self.spans)

    def segment_of(self, x: ArrayLike) -> tuple[IntArray, FloatArray]:
        """As :meth:`locate`, for the model's segments (the spans, or the whole continuous line)."""
        return self._place(x, self.segment_length, self.segments)

    @staticmethod
    def _place(x: ArrayLike, length: float, count: int) -> tuple[IntArray, FloatArray]:
        xx = np.asarray(x, dtype=float)
        index = np.clip(np.floor(xx / length), 0, count - 1).astype(np.intp)
        return index, xx - index * length

    def on_line(self, x: ArrayLike) -> NDArray[np.bool_]:
        """True where 0 ≤ x ≤ S·L."""
        xx = np.asarray(x, dtype=float)
        return (xx >= 0.0) & (xx <= self.length)

    def touched(self, lo: ArrayLike, hi: ArrayLike) -> tuple[IntArray, IntArray]:
        """(first, last) segments (inclusive) that each interval [lo, hi] overlaps; last < first
        where it is wholly off the line."""
        seg, count = self.segment_length, self.segments
        first = np.maximum(np.floor(np.asarray(lo, dtype=float) / seg), 0).astype(np.intp)
        last = np.minimum(np.ceil(np.asarray(hi, dtype=float) / seg) - 1, count - 1).astype(np.intp)
        return first, last

    def members(self, lo: ArrayLike, hi: ArrayLike) -> dict[int, list[int]]:
        """segment → the indices of the intervals [lo, hi] (m) that overlap it, segments ascending:
        the rule of :meth:`touched`, on plain floats (a few magnets: cheaper than numpy)."""
        seg, last = self.segment_length, self.segments - 1
        out: dict[int, list[int]] = {}
        for j, (a, b) in enumerate(zip(np.asarray(lo, dtype=float).tolist(), np.asarray(hi, dtype=float).tolist())):
            for g in range(max(math.floor(a / seg), 0), min(math.ceil(b / seg) - 1, last) + 1):
                out.setdefault(g, []).append(j)
        return out if len(out) < 2 else dict(sorted(out.items()))

    def segment_runs(self, lo: ArrayLike, hi: ArrayLike) -> list[tuple[int, IntArray]]:
        """(segment, indices of the intervals [lo, hi] (m) that overlap it) for every segment one
        overlaps, segments ascending: the rule of :meth:`members` (and :meth:`touched`) in numpy,

            first_j = max(⌊lo_j / L_seg⌋, 0),   last_j = min(⌈hi_j / L_seg⌉ − 1, segments − 1),

        interval j on segment g when first_j ≤ g ≤ last_j; a few numpy calls per touched segment
        whatever the number of intervals (every magnet of a train: cheaper than the loop over
        plain floats of :meth:`members`)."""
        a = np.asarray(lo, dtype=float).ravel()
        b = np.asarray(hi, dtype=float).ravel()
        if not a.size:
            return []
        seg = self.segment_length
        first = np.maximum(np.floor(a / seg), 0.0)
        last = np.minimum(np.ceil(b / seg) - 1.0, float(self.segments - 1))
        g0, g1 = float(first.min()), float(last.max())
        if not g1 >= g0:                # wholly off the line (or NaN)
            return []
        out: list[tuple[int, IntArray]] = []
        for g in range(int(g0), int(g1) + 1):
            idx = np.flatnonzero((first <= g) & (last >= g))
            if idx.size:
                out.append((g, idx))
        return out

    def swept(self, patches: LoadPatches, advance: float = 0.0) -> tuple[FloatArray, FloatArray]:
        """The intervals (lo, hi) (m) the patches cover between now and ``advance`` seconds later."""
        lo, hi = patches.edges(0.0)
        if advance:
            lo2, hi2 = patches.edges(advance)
            lo, hi = np.minimum(lo, lo2), np.maximum(hi, hi2)
        return lo, hi

    # ------------------------------------------------------------------ loads
    def local_patches(self, patches: LoadPatches, advance: float = 0.0) -> list[tuple[int, LoadPatches]]:
        """The one conversion of loads on the line into loads on its segments.

        Returns ``(segment, patches)`` for every segment that a patch touches between now and
        ``advance`` seconds later (moving at its speed, :meth:`swept`, :meth:`members`), with the
        patches that touch it in the segment's coordinates (centre − j·L_seg; the segment's model
        clips them to itself). A footprint that straddles a joint appears in both segments, each
        model taking its part.
        """
        if patches.count == 0:
            return []
        out: list[tuple[int, LoadPatches]] = []
        for g, idx in self.members(*self.swept(patches, advance)).items():
            offset = g * self.segment_length
            if len(idx) == patches.count:
                local = LoadPatches(patches.centre - offset, patches.length, patches.force_per_length,
                                    patches.speed)
            else:
                take = np.array(idx, dtype=np.intp)
                local = LoadPatches(patches.centre[take] - offset, patches.length[take],
                                    patches.force_per_length[take], patches.speed[take])
            out.append((g, local))
        return out

    def magnet_patches(self, position: ArrayLike, speed: ArrayLike, force: ArrayLike, length: float,
                       advance: float = 0.0) -> list[tuple[int, LoadPatches]]:
        """Magnets (centres m, speeds m/s, forces N, footprint ``length`` m) as per-segment local
        patches: :func:`footprint_patches` then :meth:`local_patches`."""
        return self.local_patches(footprint_patches(position, speed, force, length), advance)

    # ------------------------------------------------------------------ readout rows
    def rows(self, guideway: LinearGuideway, deck: Deck, x: ArrayLike) -> LineRows:
        """Deflection rows of ``deck`` at points x (m) over the line, for the segment model
        ``guideway``; points off the line read 0 (rigid ground)."""
        xx = np.atleast_1d(np.asarray(x, dtype=float)).ravel()
        segment, local = self.segment_of(xx)
        rows = guideway.deflection_matrix(deck, local) * self.on_line(xx)[:, None]
        return LineRows(xx, segment, rows)

    def profile_rows(self, guideway: LinearGuideway, deck: Deck, points: int) -> LineRows:
        """Deflection rows of ``deck`` along the whole line, ``points`` (≥ 2) equally spaced points
        a span: jointed, each span's own from its start to its end, so that a joint appears twice
        (x = iL as the end of span i and the start of span i + 1: the two free rail ends there
        differ); continuous, (points − 1)·S + 1 points over [0, S·L] (the same spacing). One span:
        ``linspace(0, L, points)``."""
        n = max(2, int(points))
        if not self.jointed:
            return self.rows(guideway, deck, np.linspace(0.0, self.length, (n - 1) * self.spans + 1))
        local = np.linspace(0.0, self.span_length, n)
        span_rows = guideway.deflection_matrix(deck, local)
        segment = np.repeat(np.arange(self.spans, dtype=np.intp), n)
        x = segment * self.span_length + np.tile(local, self.spans)
        return LineRows(x, segment, np.tile(span_rows, (self.spans, 1)))


def build_segment(params: GuidewayParameters) -> LinearGuideway:
    """The model of one segment of the line of ``params``: the span of ``model.formulation``
    (:func:`~.formulations.build_guideway`; jointed: every span is this model), or, for
    ``rail.continuity: continuous``, the whole line with one rail (``model.continuous``).

    Raises:
        ConfigError: continuous, where the continuous formulation is not available.
    """
    if params.rail_continuity != "continuous":
        return build_guideway(params)
    try:
        from .continuous import build_continuous_guideway
    except ModuleNotFoundError as exc:
        if exc.name != f"{__package__}.continuous":
            raise
        raise ConfigError("rail.continuity: invalid value 'continuous': the continuous-rail formulation "
                          "(model.continuous) is not available in this build; allowed: jointed") from None
    return build_continuous_guideway(params, int(params.spans))


# ---------------------------------------------------------------------- the stepper of a line
class _SegmentMixin:
    """One segment of a :class:`LineStepper` seen as a stepper (what an InterfaceJacobian reads):
    q, q̇ and time are the line's; ``step_features``/``step`` add the segment's loads for the
    coming step, which :meth:`LineStepper.advance` takes (deferred)."""

    owner: "LineStepper"
    segment: int

    def _bind(self, owner: "LineStepper", segment: int) -> None:
        self.owner = owner
        self.segment = int(segment)
        self.guideway = owner.guideway
        self.dt = owner.dt
        self.n_dof = owner.n_dof

    @property
    def q(self) -> FloatArray:  # type: ignore[override]
        """The segment's generalised displacements at t_k (a view while the line holds them)."""
        return self.owner.segment_state(self.segment)[0]

    @property
    def qdot(self) -> FloatArray:  # type: ignore[override]
        """The segment's generalised velocities at t_k."""
        return self.owner.segment_state(self.segment)[1]

    @property
    def time(self) -> float:  # type: ignore[override]
        """The line's time t_k (s)."""
        return self.owner.time

    @property
    def steps(self) -> int:  # type: ignore[override]
        """The line's step count."""
        return self.owner.steps

    def step_features(self, s0: FloatArray, s1: FloatArray) -> None:
        """Add load features s(t_k), s(t_{k+1}) of this segment to the coming step (deferred)."""
        self.owner.add_features(self.segment, s0, s1)

    def step(self, loads: LoadPatches) -> None:
        """Add patches (the segment's coordinates) to the coming step (deferred)."""
        if loads.count:
            s = Stepper.features_across_step(self, loads)  # type: ignore[arg-type]
            self.owner.add_features(self.segment, s[0], s[1])

    def reset(self, time: float = 0.0) -> None:
        raise TypeError("a segment of a line is reset with its line: LineStepper.reset")

    def acceleration(self) -> FloatArray:
        """q̈ of the segment now."""
        return self.owner.acceleration()[self.segment]


class SegmentView(_SegmentMixin, Stepper):
    """A segment of a line stepped by a non-exact integrator (readout only)."""

    def __init__(self, owner: "LineStepper", segment: int) -> None:
        self._bind(owner, segment)


class ExactSegmentView(_SegmentMixin, ExactStepper):
    """A segment of a line stepped exactly: an :class:`~.integrators.ExactStepper` to an
    :class:`~.interface.InterfaceJacobian` (its Φ, Γ0, Γ1 are the line's, shared)."""

    def __init__(self, owner: "LineStepper", segment: int) -> None:
        self._bind(owner, segment)
        assert owner.discretisation is not None
        self.discretisation = owner.discretisation


class LineStepper:
    """All segments of a line stepped together; see the module docstring.

    Args:
        line: the line.
        guideway: the model of one segment (:func:`build_segment`).
        dt: time step (s).
        method: ``integrator.method``: ``exact`` (block stepping), ``wilson`` or ``newmark``.
        wilson_theta: θ of Wilson-θ.
        rest_tolerance: ε (m) below which an unloaded segment is set to rest (exact stepping of
            more than one segment only); 0: never (exact).
        discretisation: the segment's exact discretisation at ``dt``, if already built.

    Attributes:
        time, steps: t_k (s) and the steps taken.
        discretisation: the shared exact discretisation (None for the other integrators).
        block: True when the segments are stepped as one matrix product.
    """

    def __init__(self, line: GuidewayLine, guideway: LinearGuideway, dt: float, method: str = "exact",
                 wilson_theta: float = 1.4, rest_tolerance: float = 0.0,
                 discretisation: ExactDiscretisation | None = None) -> None:
        if not (rest_tolerance >= 0.0 and math.isfinite(rest_tolerance)):
            raise ValueError(f"rest_tolerance = {rest_tolerance!r} m is out of range; allowed: >= 0 m")
        if method not in ("exact", "wilson", "newmark"):
            raise ValueError(f"integrator.method: unknown method {method!r}")
        self.line = line
        self.guideway = guideway
        self.dt = float(dt)
        self.method = method
        self.wilson_theta = float(wilson_theta)
        self.rest_tolerance = float(rest_tolerance)
        n = guideway.M.shape[0]
        self.n_dof = n
        self.segments = line.segments
        self.time = 0.0
        self.steps = 0
        self._pending: dict[int, FloatArray] = {}            # segment -> (2, n_features): s(t_k), s(t_{k+1})
        self._zero = np.zeros(n)
        self._zero.flags.writeable = False
        self._acceleration_rows: tuple[FloatArray, FloatArray] | None = None
        self._rest_weights: FloatArray | None = None
        self.block = method == "exact" and self.segments > 1
        self.discretisation: ExactDiscretisation | None = None
        self._steppers: list[Stepper | None] = []
        if method == "exact":
            self.discretisation = discretisation or ExactDiscretisation.of(guideway, self.dt)
        if self.block:
            d = self.discretisation
            assert d is not None
            loaded = loaded_coordinates(guideway.load_input)
            b = guideway.load_input[loaded]                                           # B_l (n_loaded, n_features)
            self._phi_t = np.ascontiguousarray(d.Phi.T)
            # [s_k, s_{k+1}] -> Γ0 B s_k + Γ1 B s_{k+1}, through the loaded coordinates (Γ B = Γ_l B_l)
            self._hold_t = np.ascontiguousarray(np.vstack([(d.Gamma_force0[:, loaded] @ b).T,
                                                           (d.Gamma_force1[:, loaded] @ b).T]))  # (2 n_f, 2n)
            self._state = np.zeros((self.segments, 2 * n))
            # the product's target, swapped with the state after it; the rows of segments not
            # stepped are zero in both (reset, set_state and _settle keep it so)
            self._scratch = np.zeros_like(self._state)
            self._active = np.zeros(self.segments, dtype=bool)
            self._no_features = np.zeros((0, 2, guideway.n_load_features))
            self._active_index: tuple[IntArray, slice | None] | None = None   # cached np.flatnonzero(_active)
            self._applied: tuple[list[int], FloatArray] = ([], np.zeros((0, 2, 0)))
        else:
            self._steppers = [None] * self.segments
            if self.segments == 1:
                self._steppers[0] = self._new_stepper()

    # ------------------------------------------------------------------ state
    def _new_stepper(self) -> Stepper:
        if self.method == "exact":
            st: Stepper = ExactStepper(self.guideway, self.dt, self.discretisation)
        else:
            st = make_stepper(self.guideway, self.method, self.dt, self.wilson_theta)
        st.reset(self.time)
        return st

    def segment_state(self, segment: int) -> tuple[FloatArray, FloatArray]:
        """(q, q̇) of one segment at t_k (views of the line's state; read-only zeros for a segment
        of a non-exact line that has never been loaded)."""
        if self.block:
            row = self._state[segment]
            return row[: self.n_dof], row[self.n_dof:]
        st = self._steppers[segment]
        return (self._zero, self._zero) if st is None else (st.q, st.qdot)

    @property
    def q(self) -> FloatArray:
        """Generalised displacements of every segment, (segments, n_dof) (a view with the exact
        stepper: re-read it, or copy it to keep it)."""
        if self.block:
            return self._state[:, : self.n_dof]
        return np.stack([self.segment_state(g)[0] for g in range(self.segments)])

    @property
    def qdot(self) -> FloatArray:
        """Generalised velocities of every segment, (segments, n_dof)."""
        if self.block:
            return self._state[:, self.n_dof:]
        return np.stack([self.segment_state(g)[1] for g in range(self.segments)])

    @property
    def state(self) -> FloatArray:
        """[q; q̇] of every segment, (segments, 2 n_dof) (a view with block stepping)."""
        if self.block:
            return self._state
        return np.hstack([self.q, self.qdot])

    @property
    def active(self) -> IntArray:
        """The segments that are stepped (loaded now or not at rest)."""
        if self.block:
            return np.flatnonzero(self._active)
        return np.array([g for g, st in enumerate(self._steppers) if st is not None], dtype=np.intp)

    def segment(self, index: int) -> Stepper:
        """Segment ``index`` as a stepper (a view: its state is the line's, its steps are deferred
        to :meth:`advance`), for an :class:`~.interface.InterfaceJacobian`."""
        if not 0 <= index < self.segments:
            raise IndexError(f"segment {index} of a line of {self.segments}")
        return ExactSegmentView(self, index) if self.discretisation is not None else SegmentView(self, index)

    def acceleration(self) -> FloatArray:
        """q̈ of every segment now, (segments, n_dof): M⁻¹(B_f s − C q̇ − K q) with the loads last applied."""
        if not self.block:
            return np.stack([self._zero if st is None else st.acceleration() for st in self._steppers])
        if self._acceleration_rows is None:
            g = self.guideway
            minv = np.linalg.inv(g.M)
            self._acceleration_rows = (np.ascontiguousarray(np.hstack([-minv @ g.K, -minv @ g.C]).T),
                                       np.ascontiguousarray((minv @ g.load_input).T))
        rows, load = self._acceleration_rows
        out = self._state @ rows
        segments, s = self._applied                   # the loads now applied: s(t_{k+1}) of the last step
        if segments:
            out[segments] += s[:, 1] @ load
        return out

    def reset(self, time: float = 0.0) -> None:
        """Every segment back to rest at ``time`` with no load."""
        self.time = float(time)
        self.steps = 0
        self._pending.clear()
        if self.block:
            self._state[:] = 0.0
            self._scratch[:] = 0.0
            self._active[:] = False
            self._active_index = None
            self._applied = ([], np.zeros((0, 2, 0)))
            return
        if self.segments == 1:
            assert self._steppers[0] is not None
            self._steppers[0].reset(time)
        else:
            self._steppers = [None] * self.segments

    def set_state(self, q: ArrayLike, qdot: ArrayLike) -> None:
        """Set every segment's q and q̇, each (segments, n_dof) (exact block stepping; a segment
        with a nonzero state is stepped from now on)."""
        if not self.block:
            raise TypeError("set_state: for the block stepping of an exact line of more than one segment")
        n = self.n_dof
        self._state[:, :n] = q
        self._state[:, n:] = qdot
        self._scratch[:] = 0.0
        self._active[:] = np.any(self._state != 0.0, axis=1)
        self._active_index = None

    # ------------------------------------------------------------------ stepping
    def add_features(self, segment: int, s0: FloatArray, s1: FloatArray) -> None:
        """Add load features s(t_k) = s0, s(t_{k+1}) = s1 of ``segment`` to the coming step."""
        if not 0 <= segment < self.segments:
            raise IndexError(f"segment {segment} of a line of {self.segments}")
        s = np.stack((np.asarray(s0, dtype=float), np.asarray(s1, dtype=float)))
        if segment in self._pending:
            self._pending[segment] = self._pending[segment] + s
        else:
            self._pending[segment] = s

    def step(self, loads: LoadPatches) -> None:
        """Advance t_k -> t_{k+1} under ``loads`` (patches on the line, from t_k, moving at their
        speeds; :meth:`GuidewayLine.local_patches`)."""
        if not self.block and self.segments == 1 and not self._pending:
            st = self._steppers[0]
            assert st is not None
            st.step(loads)                     # the line is the segment: its own (compiled) step
            self._stepped()
            return
        if not (self.block and loads.count):
            for g, local in self.line.local_patches(loads, self.dt):
                s = Stepper.features_across_step(self, local)  # type: ignore[arg-type]
                self.add_features(g, s[0], s[1])
            self.advance()
            return
        # block stepping: every touched segment's s(t_k), s(t_{k+1}) in one evaluation, each
        # segment seeing all the patches in its coordinates (as local_patches gives them; those
        # not on it clip to nothing, exactly zero). The edges and the segments they touch in
        # plain floats (a few patches: cheaper than numpy's per-call overhead, which dominates a
        # real-time step), the features in one call.
        dt, seg, last = self.dt, self.line.segment_length, self.segments - 1
        edges: list[tuple[float, float, float, float]] = []        # rear and front at t_k, t_{k+1}
        touched: set[int] = set()
        for c, size, v in zip(loads.centre.tolist(), loads.length.tolist(), loads.speed.tolist()):
            half = 0.5 * size                                       # as LoadPatches.edges
            lo0, hi0 = c - half, c + half
            d = v * dt
            lo1, hi1 = lo0 + d, hi0 + d
            touched.update(range(max(math.floor(min(lo0, lo1) / seg), 0), min(math.ceil(max(hi0, hi1) / seg) - 1, last) + 1))
            edges.append((lo0, hi0, lo1, hi1))
        if not touched:
            self.advance()
            return
        segments = sorted(touched)
        lo: list[list[float]] = []
        hi: list[list[float]] = []
        for g in segments:                                          # rows: t_k, t_{k+1} of each segment
            off = g * seg
            lo += [[e[0] - off for e in edges], [e[2] - off for e in edges]]
            hi += [[e[1] - off for e in edges], [e[3] - off for e in edges]]
        w = [loads.force_per_length.tolist()] * len(lo)
        s = self.guideway.load_features(np.array(lo), np.array(hi), np.array(w)).reshape(len(segments), 2, -1)
        if self._pending:
            for g, sg in zip(segments, s):
                self.add_features(g, sg[0], sg[1])
            self.advance()
            return
        self._advance_block(segments, s)
        self._stepped()

    def step_ramp(self, start: LoadPatches, end: LoadPatches) -> None:
        """Advance t_k -> t_{k+1} with the force of ``start`` at t_k and that of ``end`` at t_{k+1},
        linear in between (first-order hold): the same patches (centres at t_k, moving at their
        speeds; only their force per length differs), as a strongly coupled step takes them."""
        for (g, a), (_, b) in zip(self.line.local_patches(start, self.dt), self.line.local_patches(end, self.dt)):
            self.add_features(g, Stepper.features_across_step(self, a)[0],  # type: ignore[arg-type]
                              Stepper.features_across_step(self, b)[1])     # type: ignore[arg-type]
        self.advance()

    def advance_features(self, segments: list[int], s: FloatArray) -> None:
        """:meth:`add_features` of ``s`` (G, 2, n_features: s(t_k), s(t_{k+1}) of each of the
        ``segments``, ascending and distinct, the array then the line's) and :meth:`advance`, in one:
        with block stepping and nothing else pending, ``s`` goes to the block product as it is (no
        per-segment copies; the same doubles as add_features then advance)."""
        if not (self.block and segments and not self._pending):
            for g, sg in zip(segments, s):
                self.add_features(g, sg[0], sg[1])
            self.advance()
            return
        if not (0 <= segments[0] and segments[-1] < self.segments):
            raise IndexError(f"segments {segments} of a line of {self.segments}")
        self._advance_block(segments, s)
        self._stepped()

    def advance(self) -> None:
        """Advance t_k -> t_{k+1} with the loads added since the last step (none: free)."""
        pending, self._pending = self._pending, {}
        if self.block:
            self._advance_block(list(pending), np.stack(list(pending.values())) if pending else self._no_features)
        else:
            zero = np.zeros(self.guideway.n_load_features)
            for g, st in enumerate(self._steppers):
                s = pending.get(g)
                if s is None:
                    if st is not None:
                        st.step_features(zero, zero)
                    continue
                if st is None:
                    st = self._steppers[g] = self._new_stepper()
                st.step_features(s[0], s[1])
        self._stepped()

    def _stepped(self) -> None:
        self.time += self.dt
        self.steps += 1

    def _advance_block(self, loaded: list[int], s: FloatArray) -> None:
        """W ← Φ W on the moving segments, then + Γ0 B s_k + Γ1 B s_{k+1} on the ``loaded`` ones
        (ascending; ``s``: (G_l, 2, n_features), their features at t_k and t_{k+1})."""
        active = self._active
        for g in loaded:
            if not active[g]:
                active[loaded] = True
                self._active_index = None
                break
        if self.rest_tolerance > 0.0:
            self._settle(np.array(loaded, dtype=np.intp))
        if self._active_index is None:
            idx = np.flatnonzero(active)
            a, b = (int(idx[0]), int(idx[-1]) + 1) if idx.size else (0, 0)
            self._active_index = (idx, slice(a, b) if b - a == idx.size else None)
        idx, rows = self._active_index
        if rows is not None:                            # contiguous: the product into the scratch rows, then swap
            if rows.stop > rows.start:
                np.dot(self._state[rows], self._phi_t, out=self._scratch[rows])
                self._state, self._scratch = self._scratch, self._state
        else:
            self._state[idx] = self._state[idx] @ self._phi_t
        if len(loaded) == 1:
            self._state[loaded[0]] += s.reshape(-1) @ self._hold_t
        elif loaded:
            self._state[loaded] += s.reshape(len(loaded), -1) @ self._hold_t
        self._applied = (loaded, s)

    def _settle(self, loaded: IntArray) -> None:
        """Set to rest the unloaded segments whose deflection bound is within the rest tolerance."""
        if self._rest_weights is None:
            x = np.linspace(0.0, self.line.segment_length, 257)
            a = np.max([np.abs(self.guideway.deflection_matrix(deck, x)).max(axis=0) for deck in DECKS], axis=0)
            self._rest_weights = np.concatenate([a, self.dt * a])
        candidates = np.flatnonzero(self._active)
        candidates = candidates[~np.isin(candidates, loaded)]
        if candidates.size:
            bound = np.abs(self._state[candidates]) @ self._rest_weights
            resting = candidates[bound <= self.rest_tolerance]
            if resting.size:
                self._state[resting] = 0.0
                self._scratch[resting] = 0.0
                self._active[resting] = False
                self._active_index = None


def line_stepper(params: GuidewayParameters, guideway: LinearGuideway | None = None,
                 rest_tolerance: float = 0.0) -> LineStepper:
    """The :class:`LineStepper` of ``params`` (``integrator.method``, ``integrator.dt``), on
    ``guideway`` (the segment's model, :func:`build_segment` by default)."""
    line = GuidewayLine.of(params)
    segment = build_segment(params) if guideway is None else guideway
    return LineStepper(line, segment, params.dt, params.integrator, params.wilson_theta, rest_tolerance)


def stepper_of_line(params: GuidewayParameters, guideway: LinearGuideway | None = None,
                    rest_tolerance: float = 0.0) -> Stepper | LineStepper:
    """What steps the line of ``params`` in the node, the monolithic coupled run and replay.

    A line of one segment (``spans: 1``, or a continuous rail: one model over the whole line) is
    stepped by the segment's own stepper (:func:`~.integrators.make_stepper`: q of shape
    (n_dof,), bit for bit the single span as it always ran); a line of several by the
    :class:`LineStepper` (q of shape (segments, n_dof)). Both take ``step(patches)`` of loads on
    the line (m from the start of span 1) and ``reset(t)``; :meth:`LineRows.apply` reads either,
    and :func:`~.rail.rail_under_magnets` builds the rail readout of either
    (:class:`~.interface.InterfaceJacobian` or :class:`LineInterface`).

    ``guideway``: the segment's model (:func:`build_segment`), if already built.
    """
    segment = build_segment(params) if guideway is None else guideway
    if GuidewayLine.of(params).segments == 1:
        return make_stepper(segment, params.integrator, params.dt, params.wilson_theta)
    return line_stepper(params, segment, rest_tolerance)


# ---------------------------------------------------------------------- the interface of a line
class LineInterface:
    """The rail under the magnets over a line, and the strong coupling's prediction and step.

    The same API as :class:`~.interface.InterfaceJacobian` (``rail``, ``predict``,
    ``step_strong``), positions on the line (m from the start of span 1): each segment a magnet
    set touches is read through an InterfaceJacobian of that segment (a few of them, reused
    across segments: their operators depend on the local positions only), and the results are
    summed per magnet.

    Args:
        stepper: the line's stepper.
        magnet_length: m, footprint l of every magnet.

    Raises:
        ValueError: l ≤ 0.
    """

    def __init__(self, stepper: LineStepper, magnet_length: float) -> None:
        if not magnet_length > 0.0:
            raise ValueError(f"load.length = {magnet_length!r} m is out of range; allowed: > 0 m")
        self.stepper = stepper
        self.line = stepper.line
        #: the model of one segment (what :class:`~.rail.RailUnderMagnets` reports as its guideway)
        self.guideway = stepper.guideway
        self.dt = stepper.dt
        self.length = float(magnet_length)
        #: True when the stepper is exact: only then are :meth:`predict` and :meth:`step_strong` available.
        self.exact = stepper.discretisation is not None
        self._slots: list[InterfaceJacobian] = []
        self._views: list[_SegmentMixin] = []
        self._groups: tuple[tuple[bytes, bytes, float], list[tuple[int, IntArray | slice, FloatArray]]] | None = None
        #: the last membership: (⌊lo/L_seg⌋, ⌈hi/L_seg⌉ of every footprint as bytes, its runs)
        self._runs: tuple[bytes, list[tuple[int, IntArray | slice]]] | None = None
        #: the compiled kernels and plan of the segment's InterfaceJacobian (False: not looked up yet)
        self._compiled: tuple[Any, FloatArray, int] | None | bool = False
        #: (the groups of the last prediction, each group's load features U_k, U_{k+1} from it)
        self._predicted: tuple[list[tuple[int, IntArray | slice, FloatArray]], list[FloatArray]] | None = None

    def interface(self, slot: int, segment: int) -> InterfaceJacobian:
        """The ``slot``-th InterfaceJacobian of this line, pointed at ``segment``."""
        if slot >= len(self._slots):
            while len(self._slots) <= slot:
                ij = InterfaceJacobian(self.stepper.segment(0), self.length)
                self._slots.append(ij)
                self._views.append(ij.stepper)           # type: ignore[arg-type]
        self._views[slot].segment = segment
        return self._slots[slot]

    def groups(self, position: ArrayLike, speed: ArrayLike, advance: float = 0.0
               ) -> list[tuple[int, IntArray | slice, FloatArray]]:
        """(segment, magnet indices (a slice where they run), local centres) of every segment the footprints touch between
        now and ``advance`` seconds later (the last answer is kept: predict and step_strong of one
        step ask for the same)."""
        x = np.asarray(position, dtype=float).ravel()
        if self.line.segments == 1:
            return [(0, np.arange(x.size), x)]
        v = _like(speed, x)
        key = (x.tobytes(), v.tobytes(), float(advance))
        if self._groups is not None and self._groups[0] == key:
            return self._groups[1]
        half = 0.5 * self.length
        lo, hi = x - half, x + half
        if advance:
            lo, hi = np.minimum(lo, lo + v * advance), np.maximum(hi, hi + v * advance)
        seg = self.line.segment_length
        # which segments each footprint touches changes only when one crosses a joint: the
        # unclipped ⌊lo/L_seg⌋, ⌈hi/L_seg⌉ (the rule of GuidewayLine.members) as the key of the runs
        first, last = np.floor(lo / seg), np.ceil(hi / seg)
        where = first.tobytes() + last.tobytes()
        if self._runs is None or self._runs[0] != where:
            runs: list[tuple[int, IntArray | slice]] = []
            for g, members in self.line.segment_runs(lo, hi):
                # magnets in order along the line touch a segment as a run: a slice (views, no copies)
                k0, k1 = int(members[0]), int(members[-1]) + 1
                runs.append((g, slice(k0, k1) if k1 - k0 == members.size else members))
            self._runs = (where, runs)
        out = [(g, idx, x[idx] - g * seg) for g, idx in self._runs[1]]
        self._groups = (key, out)
        return out

    def _kernels(self) -> tuple[Any, FloatArray, int] | None:
        """(compiled kernels, plan, n_features) of the segment's InterfaceJacobian (the plan depends
        on the segment's model only, so one serves every segment), or None: the numpy twin runs."""
        if self._compiled is False:
            ij = self.interface(0, 0)
            plan = ij.kernel_plan           # None where the numpy twin runs
            self._compiled = (kernels.compiled, plan, ij.guideway.n_load_features) if plan is not None else None
        return self._compiled      # type: ignore[return-value]

    def _one_segment(self, x: FloatArray) -> int | None:
        """The segment that holds every footprint centred at ``x`` (m), −1 when all are off the
        line, None when they touch several (the rule of :meth:`GuidewayLine.members`, on floats)."""
        if not x.size:
            return -1
        xs = x.tolist()
        half, seg, last = 0.5 * self.length, self.line.segment_length, self.line.segments - 1
        first = max(math.floor((min(xs) - half) / seg), 0)
        end = min(math.ceil((max(xs) + half) / seg) - 1, last)
        if end < first:                 # the footprints' hull misses the line: so does each
            return -1
        return first if end == first else None

    def rail(self, position: ArrayLike, speed: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """(r m, ṙ m/s) under magnets at ``position`` (m) moving at ``speed`` (m/s) now: the
        package's rail readout over the line (footprint mean over l, total rate)."""
        x = np.asarray(position, dtype=float).ravel()
        v = _like(speed, x)
        if self.line.segments == 1:
            return self.interface(0, 0).rail(x, v)
        one = self._one_segment(x)
        if one is not None:             # every footprint within one segment (the common case): its readout
            if one < 0:
                return np.zeros(x.size), np.zeros(x.size)
            return self.interface(0, one).rail(x - one * self.line.segment_length, v)
        groups = self.groups(x, v)
        fast = self._kernels()
        if fast is not None:
            # each segment's compiled readout of its own state (InterfaceJacobian.rail's kernel)
            both = np.zeros((2, x.size))
            try:
                for g, idx, local in groups:
                    q, qdot = self.stepper.segment_state(g)
                    part = np.empty(2 * local.size)
                    fast[0].interface_rail(fast[1], q, qdot, local, v[idx], part)
                    both[:, idx] += part.reshape(2, -1)
                return both[0], both[1]
            except ValueError:          # strided or non-float64 inputs: the general path converts
                pass
        r, rate = np.zeros(x.size), np.zeros(x.size)
        for slot, (g, idx, local) in enumerate(groups):
            ri, di = self.interface(slot, g).rail(local, v[idx])
            r[idx] += ri
            rate[idx] += di
        return r, rate

    def segment_rows(self, position: ArrayLike, speed: ArrayLike
                     ) -> list[tuple[int, IntArray | slice, FloatArray, FloatArray]]:
        """(segment g, magnet indices, R_g, R'_g) for every segment the footprints touch, with
        r = Σ_g R_g w_g and ṙ = Σ_g R'_g w_g over the segments of each magnet (w_g = [q_g; q̇_g]):
        each segment's :meth:`~.interface.InterfaceJacobian.readout_rows` at the magnets' local
        positions (they depend on the positions only, so one InterfaceJacobian serves every segment).
        Magnets may be many (e.g. every magnet at every recorded time of a replay)."""
        x = np.asarray(position, dtype=float).ravel()
        v = _like(speed, x)
        return [(g, idx, *self.interface(0, g).readout_rows(local, v[idx])) for g, idx, local in self.groups(x, v)]

    def readout_rows(self, position: ArrayLike, speed: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """(R, R'): rows (n × segments·2N) with r = R w and ṙ = R' w for magnets at ``position`` (m)
        moving at ``speed`` (m/s), w = ``LineStepper.state.ravel()`` (segment after segment, each
        [q; q̇]); each segment's block is its :meth:`~.interface.InterfaceJacobian.readout_rows`
        (:meth:`segment_rows`)."""
        x = np.asarray(position, dtype=float).ravel()
        v = _like(speed, x)
        if self.line.segments == 1:
            return self.interface(0, 0).readout_rows(x, v)
        width = 2 * self.stepper.n_dof
        r = np.zeros((x.size, self.line.segments, width))
        rate = np.zeros_like(r)
        for g, idx, rows, rate_rows in self.segment_rows(x, v):
            r[idx, g], rate[idx, g] = rows, rate_rows
        return r.reshape(x.size, -1), rate.reshape(x.size, -1)

    def predict(self, position: ArrayLike, speed: ArrayLike, force: ArrayLike) -> RailPrediction:
        """The rail prediction of the coming step for magnets at ``position`` (m, t_k) moving at
        ``speed`` holding ``force`` (N); see :meth:`~.interface.InterfaceJacobian.predict`.

        Raises:
            ValueError: the stepper is not exact (names ``integrator.method``).
        """
        x = np.asarray(position, dtype=float).ravel()
        v = _like(speed, x)
        f = np.asarray(force, dtype=float).ravel()
        if self.line.segments == 1:
            return self.interface(0, 0).predict(x, v, f)
        self.interface(0, 0)._require_exact()
        n = x.size
        groups = self.groups(x, v, self.dt)
        self._predicted = None
        fast = self._kernels()
        if fast is not None and n:
            out = self._predict_compiled(fast, groups, x, v, f)
            if out is not None:
                return out
        deflection, rate = np.zeros(n), np.zeros(n)
        sensitivity, rate_sensitivity = np.zeros((n, n)), np.zeros((n, n))
        for slot, (g, idx, local) in enumerate(groups):
            p = self.interface(slot, g).predict(local, v[idx], f[idx])
            block = (idx, idx) if isinstance(idx, slice) else np.ix_(idx, idx)
            deflection[idx] += p.deflection
            rate[idx] += p.rate
            sensitivity[block] += p.sensitivity
            rate_sensitivity[block] += p.rate_sensitivity
        return RailPrediction(time=float(self.stepper.time), dt=self.dt, position=x + v * self.dt, force=f,
                              deflection=deflection, rate=rate, sensitivity=sensitivity,
                              rate_sensitivity=rate_sensitivity)

    def _predict_compiled(self, fast: tuple[Any, FloatArray, int],
                          groups: list[tuple[int, IntArray | slice, FloatArray]], x: FloatArray, v: FloatArray,
                          f: FloatArray) -> RailPrediction | None:
        """:meth:`predict` through each segment's compiled ``interface_predict`` (the kernel of
        :meth:`~.interface.InterfaceJacobian.predict`, on the segment's state and its magnets),
        summed per magnet as the general path sums them (the same doubles); each segment's load
        features U_k, U_{k+1} are kept for :meth:`step_strong`. None: inputs the kernel does not
        take (the general path converts them)."""
        kernel, plan, nf = fast
        n = x.size
        rails, sens = np.zeros((2, n)), np.zeros((2, n, n))
        caches = []
        try:
            for g, idx, local in groups:
                q, qdot = self.stepper.segment_state(g)
                m = local.size
                cache, out = np.empty(2 * nf * m), np.empty(3 * m + 2 * m * m)
                kernel.interface_predict(plan, q, qdot, local, v[idx], f[idx], cache, out)
                rails[:, idx] += out[m: 3 * m].reshape(2, m)
                if isinstance(idx, slice):
                    sens[:, idx, idx] += out[3 * m:].reshape(2, m, m)
                else:
                    sens[:, idx[:, None], idx] += out[3 * m:].reshape(2, m, m)
                caches.append(cache)
        except ValueError:
            return None
        self._predicted = (groups, caches)
        return frozen_record(RailPrediction, time=float(self.stepper.time), dt=self.dt, position=x + v * self.dt,
                             force=f, deflection=rails[0], rate=rails[1], sensitivity=sens[0],
                             rate_sensitivity=sens[1])

    def step_strong(self, position: ArrayLike, speed: ArrayLike, force_start: ArrayLike,
                    force_end: ArrayLike) -> None:
        """Advance the line t_k -> t_{k+1} with ``force_start`` (N) at ``position`` (m, t_k) and
        ``force_end`` at position + speed·dt, linear in between (FOH); every segment steps.

        Raises:
            ValueError: the stepper is not exact (names ``integrator.method``).
        """
        x = np.asarray(position, dtype=float).ravel()
        v = _like(speed, x)
        f0 = np.asarray(force_start, dtype=float).ravel()
        f1 = np.asarray(force_end, dtype=float).ravel()
        self.interface(0, 0)._require_exact()
        if self.line.segments == 1:
            self.interface(0, 0).step_strong(x, v, f0, f1)
        else:
            groups = self.groups(x, v, self.dt)
            fast = self._kernels()
            if fast is not None and self._step_compiled(fast, groups, v, f0, f1):
                return
            for slot, (g, idx, local) in enumerate(groups):
                self.interface(slot, g).step_strong(local, v[idx], f0[idx], f1[idx])
        self.stepper.advance()

    def _step_compiled(self, fast: tuple[Any, FloatArray, int], groups: list[tuple[int, IntArray | slice, FloatArray]],
                       v: FloatArray, f0: FloatArray, f1: FloatArray) -> bool:
        """:meth:`step_strong` over several segments through the compiled ``interface_features``
        (each segment's s(t_k) = U_k F_k, s(t_{k+1}) = U_{k+1} F_{k+1}: the kernel of
        :meth:`~.interface.InterfaceJacobian.step_strong`, from the U of the prediction at the same
        magnets, else computed here), then one :meth:`LineStepper.advance_features`. False: inputs
        the kernel does not take (nothing stepped; the general path converts them)."""
        kernel, plan, nf = fast
        predicted = self._predicted
        caches = predicted[1] if predicted is not None and predicted[0] is groups else None
        s = np.empty((len(groups), 2, nf))
        try:
            for i, (g, idx, local) in enumerate(groups):
                if caches is None:
                    cache = np.empty(2 * nf * local.size)
                    kernel.interface_predict(plan, None, None, local, v[idx], None, cache, np.empty(local.size))
                else:
                    cache = caches[i]
                kernel.interface_features(cache, f0[idx], f1[idx], s[i])
        except ValueError:
            return False
        self.stepper.advance_features([g for g, _, _ in groups], s)
        return True
