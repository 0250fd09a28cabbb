"""The guideway's side of the strong (implicit) vehicle–guideway coupling: rail prediction and
interface Jacobian over one step.

The exact first-order-hold step of the guideway (:class:`~.integrators.ExactDiscretisation`),
with the magnet forces F (N, one per magnet, DOWNWARD positive on the rail) spread uniformly over
footprints of length l centred at x, is

    w_{k+1} = Φ w_k + Γ0 s_k + Γ1 s_{k+1},     w = [q; q̇],   s = U(x) F

with U(x) (n_features × n) the load features of a unit force per magnet (Eq. 12 of Wang et al.,
J. Sound Vib. 305 (2007) 621–640, for patches of 1/l N/m) and Γ0, Γ1 the hold matrices of the
step (Γ = Γ_force · load_input). The magnets move at their speeds v: x_{k+1} = x_k + v dt. The
rail under each magnet at t_{k+1} is read by the same rows as the node's readout
(``GuidewaySim.rail_at``): the footprint mean r = R(x_{k+1}) w and its total rate as the
footprint moves, ṙ = R'(x_{k+1}) w, which includes the transport term [v z(b) − v z(a)]/l of the
edges that are on the span. Both rows are linear in w, so

    r_{k+1} = r̂_{k+1} + S (F_{k+1} − F_k),       ṙ_{k+1} = ṙ̂_{k+1} + S' (F_{k+1} − F_k)
    r̂_{k+1} = R_{k+1} (Φ w_k + Γ0 U_k F_k + Γ1 U_{k+1} F_k)      (free response, F held at F_k)
    S       = R_{k+1} Γ1 U_{k+1},    S' = R'_{k+1} Γ1 U_{k+1}       (n × n; m/N and m/(s·N))

exactly (to rounding): the interface Jacobian of implicit co-simulation (Schweizer, Li & Lu,
"Stabilized implicit co-simulation methods: solver coupling based on constitutive laws",
Arch. Appl. Mech. 85 (2015) 1559–1594; Schweizer & Lu, "Predictor/corrector co-simulation
approaches for solver coupling with algebraic constraints", ZAMM 95 (2015) 911–938). A vehicle
that answers F_{k+1} consistent with r_{k+1}(F_{k+1}) makes one exchange per step equal to the
monolithic solution of the discretised coupled system; :meth:`InterfaceJacobian.step_strong`
then takes the guideway step with (F_k at x_k, F_{k+1} at x_{k+1}).

Only the exact stepper (``integrator.method: exact``) has the Φ, Γ0, Γ1 this needs. SI units;
deflections positive DOWNWARD.

Compiled path (modal formulations, where ``model/_kernels.c`` is built): :meth:`~InterfaceJacobian.rail`,
:meth:`~InterfaceJacobian.predict` and the load features of :meth:`~InterfaceJacobian.step_strong`
are one call each of its ``interface_rail``, ``interface_predict`` and ``interface_features`` on
a plan packed once (Φ, Γ0, Γ1 on the loaded coordinates, B, the Chebyshev coefficients of the
readout), with the products associated as

    P = B_l U_{k+1},  G = Γ1_l P = Γ1 U_{k+1},  r̂ = R (Φ w + Γ0_l B_l U_k F_k + G F_k),  S = R G

(Γ_l, B_l: the columns and rows of the loaded generalised coordinates, Γ B = Γ_l B_l exactly),
which is the same linear map as the numpy twin below to rounding (test_compiled_strong_guideway.py:
1e-12 of the largest value); the numpy path stays the reference (``compiled=False``, or
``MAGLEV_GUIDEWAY_KERNELS=numpy``) and serves the other formulations (``fe``).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ..records import frozen_record
from . import kernels
from .integrators import ExactStepper, Stepper
from .kernels import patch_features
from .readout import FootprintSeries
from .structure import FloatArray, LinearGuideway, loaded_coordinates

__all__ = ["InterfaceJacobian", "RailPrediction"]


@dataclass(frozen=True)
class RailPrediction:
    """What the rail under the magnets does over the coming step t_k -> t_{k+1} (one per magnet).

    The rail at t_{k+1} for end forces F is ``deflection + sensitivity @ (F − force)`` and its rate
    ``rate + rate_sensitivity @ (F − force)`` (exact for the linear guideway).
    """

    time: float                  #: s, t_k (the request this prediction belongs to)
    dt: float                    #: s, step
    position: FloatArray         #: m, magnet centres at t_{k+1}
    force: FloatArray            #: N, F_k: the force held at the start of the step (downward +)
    deflection: FloatArray       #: m, r̂_{k+1}: rail at t_{k+1} with F_{k+1} = F_k
    rate: FloatArray             #: m/s, ṙ̂_{k+1}
    sensitivity: FloatArray      #: m/N, S = ∂r_{k+1}/∂F_{k+1} (n × n; row: magnet read, column: force)
    rate_sensitivity: FloatArray  #: m/(s·N), S' = ∂ṙ_{k+1}/∂F_{k+1}

    @property
    def count(self) -> int:
        """Number of magnets n."""
        return int(self.force.size)

    def rail(self, force: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """(r_{k+1} m, ṙ_{k+1} m/s) under each magnet if the vehicle ends the step with ``force`` (N)."""
        df = np.asarray(force, dtype=float) - self.force
        return self.deflection + self.sensitivity @ df, self.rate + self.rate_sensitivity @ df


class InterfaceJacobian:
    """Rail prediction and interface Jacobian of a guideway under magnets of one footprint length.

    The readout (:meth:`rail`, :meth:`readout_rows`) is the one rail readout under the magnets of
    the package (the guideway node publishes it) and works with any stepper; the prediction and the
    strong step need the exact one (:attr:`exact`).

    Args:
        stepper: the guideway's stepper (its state is read; :meth:`step_strong` advances an
            :class:`~.integrators.ExactStepper`).
        magnet_length: m, footprint l of every magnet (the guideway's ``load.length``).
        compiled: use the compiled kernels where built (modal formulations); False: the numpy twin.

    Raises:
        ValueError: l ≤ 0.
    """

    def __init__(self, stepper: Stepper, magnet_length: float, compiled: bool = True) -> None:
        if not magnet_length > 0.0:
            raise ValueError(f"load.length = {magnet_length!r} m is out of range; allowed: > 0 m")
        self.stepper = stepper
        self.guideway: LinearGuideway = stepper.guideway
        self.dt = float(stepper.dt)
        self.length = float(magnet_length)
        self.span = float(self.guideway.span_length)
        #: True when the stepper is exact: only then are :meth:`predict` and :meth:`step_strong` available.
        self.exact = isinstance(stepper, ExactStepper)
        if self.exact:
            d = stepper.discretisation
            b = self.guideway.load_input
            self._phi = d.Phi
            self._g0 = d.Gamma_force0 @ b            # (2N, n_features)
            self._g1 = d.Gamma_force1 @ b
        self._series = FootprintSeries.fit(self.guideway, self.length)
        width = max(self.guideway.n_load_features, self._series.degree if self._series is not None else 0)
        self._t_at_0 = (-1.0) ** np.arange(width)      # T_j at the span's start (argument −1)
        self._half = np.array([-0.5, 0.5]) * self.length
        self._cache: tuple[bytes, tuple[FloatArray, ...]] | None = None
        self._next: tuple[bytes, FloatArray, FloatArray] | None = None
        #: the compiled kernels and their plan (None: the numpy twin runs)
        self._kernel = kernels.compiled if compiled and self._series is not None else None
        if self._kernel is not None and not hasattr(self._kernel, "interface_predict"):
            self._kernel = None     # an extension built before these kernels existed
        self._plan = self._pack_plan() if self._kernel is not None else None
        self._features: tuple[bytes, FloatArray] | None = None    # U_k, U_{k+1} of the last magnets
        self._nf = self.guideway.n_load_features

    @property
    def kernel_plan(self) -> FloatArray | None:
        """The compiled kernels' plan (:meth:`_pack_plan`), or None where the numpy twin runs."""
        return self._plan

    def _pack_plan(self) -> FloatArray:
        """The plan of the compiled kernels (layout: ``_kernels.c``, "strong coupling's guideway side")."""
        assert self._series is not None
        g, deg = self.guideway, self._series.degree
        nq, nf = g.n_dof, g.n_load_features
        m = self._series.state_map
        if self.exact:
            d = self.stepper.discretisation
            loaded = loaded_coordinates(g.load_input)
            phi, g0, g1, bl = d.Phi, d.Gamma_force0[:, loaded], d.Gamma_force1[:, loaded], g.load_input[loaded]
        else:                   # the readout only
            phi, g0, g1, bl = np.zeros((2 * nq, 2 * nq)), np.zeros((2 * nq, 0)), np.zeros((2 * nq, 0)), np.zeros((0, nf))
        header = [nq, bl.shape[0], nf, deg, self.span, self.length, self.dt]
        a_int, a_defl = m[:deg, :nq], m[2 * deg:, :nq]
        parts = [phi.T, g0.T, g1.T, bl.T, a_int.T, a_defl.T, a_int @ g1[:nq], a_defl @ g1[:nq], a_int @ g1[nq:]]
        return np.concatenate([np.asarray(header, dtype=float)] + [np.ascontiguousarray(a, dtype=float).ravel()
                                                                  for a in parts])

    @staticmethod
    def _magnets(position: ArrayLike, speed: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """(x, v) for the compiled kernels: as given when both are float64 vectors of one length
        (the kernels check contiguity and sizes: a ValueError sends the caller to
        :meth:`_converted`), else converted."""
        if (type(position) is np.ndarray and type(speed) is np.ndarray and position.ndim == 1
                and position.shape == speed.shape):
            return position, speed      # type: ignore[return-value]
        return InterfaceJacobian._converted(position, speed)

    @staticmethod
    def _converted(position: ArrayLike, speed: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """(x, v) as contiguous float64 vectors of one length (v broadcast)."""
        x = np.ascontiguousarray(position, dtype=float).ravel()
        v = np.asarray(speed, dtype=float)
        if v.shape != x.shape:
            v = np.broadcast_to(v, x.shape)
        return x, np.ascontiguousarray(v)

    # ------------------------------------------------------------------ operators
    def unit_features(self, position: ArrayLike) -> FloatArray:
        """U(x): load features of 1 N on each magnet's footprint, shape (n_features, n)."""
        x = np.asarray(position, dtype=float).reshape(-1, 1)
        return self.guideway.load_features(x - 0.5 * self.length, x + 0.5 * self.length,
                                           1.0 / self.length).T

    def readout_rows(self, position: ArrayLike, speed: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """(R, R'): rows (n × 2N) with r = R w and ṙ = R' w for magnets at ``position`` (m) moving
        at ``speed`` (m/s), w = [q; q̇]; the readout of ``GuidewaySim.rail_at`` as matrices."""
        x = np.asarray(position, dtype=float).ravel()
        v = np.broadcast_to(np.asarray(speed, dtype=float), x.shape)
        if self._next is not None and self._next[0] == x.tobytes() + np.ascontiguousarray(v).tobytes():
            return self._next[1], self._next[2]     # the rows at x_{k+1} of the last prediction
        if self._series is not None:
            return self._series_rows(self._edge_features(x, v, np.empty(0), 0)[0], x.size)
        lo, hi = x + self._half[0], x + self._half[1]
        on_lo = ((lo > 0.0) & (lo < self.span)) * v
        on_hi = ((hi > 0.0) & (hi < self.span)) * v
        g = self.guideway
        n_dof = g.M.shape[0]
        mean = g.footprint_matrix("rail", lo, hi)
        z_lo = g.deflection_matrix("rail", lo) / self.length
        z_hi = g.deflection_matrix("rail", hi) / self.length
        r = np.hstack([mean, np.zeros((x.size, n_dof))])
        rate = np.hstack([on_hi[:, None] * z_hi - on_lo[:, None] * z_lo, mean])
        return r, rate

    def _edge_features(self, x1: FloatArray, v: FloatArray, x0: FloatArray, nf: int) -> tuple[FloatArray, int]:
        """One call of the compiled Chebyshev kernel (:func:`~.kernels.patch_features`, its
        three-term recurrence) for everything a step needs, rows of width max(nf, degree):
        [T(b) − T(a)] of the footprints at ``x1`` (clipped to the span), then v·[T(e) − T(0)] of
        their rear and front edges e while on the span (the transport term), then
        [T(b) − T(a)]/l of the footprints at ``x0`` (the load features U_k, if given)."""
        assert self._series is not None
        lo1, hi1 = x1 + self._half[0], x1 + self._half[1]
        on_lo = ((lo1 > 0.0) & (lo1 < self.span)) * v
        on_hi = ((hi1 > 0.0) & (hi1 < self.span)) * v
        zero = np.zeros_like(x1)
        lo = np.concatenate([lo1, zero, zero, x0 + self._half[0]])
        hi = np.concatenate([hi1, lo1, hi1, x0 + self._half[1]])
        w = np.concatenate([np.ones_like(x1), on_lo, on_hi, np.full(x0.size, 1.0 / self.length)])
        width = max(nf, self._series.degree)
        table = patch_features(lo[:, None], hi[:, None], w[:, None], self.span, width)
        n = x1.size
        # v·T(e) = v·[T(e) − T(0)] + v·T(0), T_j(0 ↦ −1) = (−1)^j
        table[n: 2 * n] += on_lo[:, None] * self._t_at_0[:width]
        table[2 * n: 3 * n] += on_hi[:, None] * self._t_at_0[:width]
        return table, width

    def _series_rows(self, table: FloatArray, n: int) -> tuple[FloatArray, FloatArray]:
        """Readout rows (R, R') from the first 3n rows of :meth:`_edge_features`."""
        assert self._series is not None
        deg, m = self._series.degree, self._series.state_map
        dp = table[:n, :deg]
        edges = table[2 * n: 3 * n, :deg] - table[n: 2 * n, :deg]
        return dp @ m[:deg], dp @ m[deg: 2 * deg] + edges @ m[2 * deg:]

    def operators(self, position: ArrayLike, speed: ArrayLike
                  ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
        """(x_{k+1}, U_k, U_{k+1}, R_{k+1}, R'_{k+1}) for magnets at ``position`` (m, t_k) moving at
        ``speed`` (m/s). Modal formulations: one Chebyshev evaluation at the 4n footprint edges
        (the load features are T(b) − T(a) of the clipped footprint over l, as
        ``ModalGuideway.load_features``); the others: the model's own operators. The last result
        is kept, so :meth:`predict` then :meth:`step_strong` at the same magnets build them once."""
        x0 = np.asarray(position, dtype=float).ravel()
        v = np.ascontiguousarray(np.broadcast_to(np.asarray(speed, dtype=float), x0.shape))
        key = x0.tobytes() + v.tobytes()
        if self._cache is not None and self._cache[0] == key:
            return self._cache[1]
        n = x0.size
        x1 = x0 + v * self.dt
        if self._series is not None:
            nf = self.guideway.n_load_features
            table, _ = self._edge_features(x1, v, x0, nf)
            u = np.concatenate([table[3 * n:, :nf], table[:n, :nf] * (1.0 / self.length)]).T
            r_rows, rate_rows = self._series_rows(table, n)
        else:
            u = self.unit_features(np.concatenate([x0, x1]))
            r_rows, rate_rows = self.readout_rows(x1, v)
        ops = (x1, u[:, :n], u[:, n:], r_rows, rate_rows)
        self._cache = (key, ops)
        self._next = (x1.tobytes() + v.tobytes(), r_rows, rate_rows)
        return ops

    # ------------------------------------------------------------------ one step
    def predict(self, position: ArrayLike, speed: ArrayLike, force: ArrayLike) -> RailPrediction:
        """The rail prediction for magnets at ``position`` (m, centres at t_k = the stepper's time),
        moving at ``speed`` (m/s), holding ``force`` (N, F_k) from the stepper's current state.

        Raises:
            ValueError: the stepper is not exact (names ``integrator.method``).
        """
        self._require_exact()
        if self._kernel is not None:
            return self._predict_compiled(position, speed, force)
        x1, u0, u1, r_rows, rate_rows = self.operators(position, speed)
        f0 = np.asarray(force, dtype=float).ravel()
        st = self.stepper
        g1u1 = self._g1 @ u1                                          # (2N, n)
        free = self._phi @ np.concatenate([st.q, st.qdot]) + self._g0 @ (u0 @ f0) + g1u1 @ f0
        return RailPrediction(time=float(st.time), dt=self.dt, position=x1, force=f0,
                              deflection=r_rows @ free, rate=rate_rows @ free,
                              sensitivity=r_rows @ g1u1, rate_sensitivity=rate_rows @ g1u1)

    def _predict_compiled(self, position: ArrayLike, speed: ArrayLike, force: ArrayLike) -> RailPrediction:
        """:meth:`predict` in one call of the compiled ``interface_predict``; U_k, U_{k+1} are kept
        for :meth:`step_strong` at the same magnets."""
        assert self._kernel is not None
        x0, v = self._magnets(position, speed)
        f0 = np.asarray(force, dtype=float).ravel()
        n = x0.size
        if n == 0 or f0.size != n:
            raise ValueError(f"force has {f0.size} values for {n} magnets; expected one per magnet (n >= 1)")
        st = self.stepper
        cache = np.empty(2 * self._nf * n)
        out = np.empty(3 * n + 2 * n * n)
        try:
            self._kernel.interface_predict(self._plan, st.q, st.qdot, x0, v, f0, cache, out)
        except ValueError:      # strided or non-float64 inputs: convert, retry (bad sizes raise again)
            x0, v = self._converted(position, speed)
            self._kernel.interface_predict(self._plan, np.ascontiguousarray(st.q, dtype=float),
                                           np.ascontiguousarray(st.qdot, dtype=float), x0, v,
                                           np.ascontiguousarray(f0), cache, out)
        self._features = (x0.tobytes() + v.tobytes(), cache)
        sens = out[3 * n:].reshape(2, n, n)
        return frozen_record(RailPrediction, time=float(st.time), dt=self.dt, position=out[:n], force=f0,
                             deflection=out[n: 2 * n], rate=out[2 * n: 3 * n], sensitivity=sens[0],
                             rate_sensitivity=sens[1])

    def step_strong(self, position: ArrayLike, speed: ArrayLike, force_start: ArrayLike,
                    force_end: ArrayLike) -> None:
        """Advance the stepper t_k -> t_{k+1} with ``force_start`` (N) at ``position`` (m, t_k) and
        ``force_end`` at position + speed·dt, the force varying linearly in between (FOH).

        Raises:
            ValueError: the stepper is not exact (names ``integrator.method``).
        """
        self._require_exact()
        if self._kernel is not None:
            self._step_strong_compiled(position, speed, force_start, force_end)
            return
        _, u0, u1, _, _ = self.operators(position, speed)
        self.stepper.step_features(u0 @ np.asarray(force_start, dtype=float).ravel(),
                                   u1 @ np.asarray(force_end, dtype=float).ravel())

    def _step_strong_compiled(self, position: ArrayLike, speed: ArrayLike, force_start: ArrayLike,
                              force_end: ArrayLike) -> None:
        """:meth:`step_strong` with the load features of the compiled ``interface_features`` (from
        the U_k, U_{k+1} of :meth:`predict` at the same magnets, else computed here)."""
        assert self._kernel is not None
        x0, v = self._magnets(position, speed)
        fs, fe = force_start, force_end
        key = x0.tobytes() + v.tobytes()
        s = np.empty((2, self._nf))
        for attempt in (0, 1):
            try:
                if self._features is None or self._features[0] != key:
                    cache = np.empty(2 * self._nf * x0.size)
                    self._kernel.interface_predict(self._plan, None, None, x0, v, None, cache, np.empty(x0.size))
                    self._features = (key, cache)
                self._kernel.interface_features(self._features[1], fs, fe, s)
                break
            except ValueError:
                if attempt:     # bad sizes: name them
                    raise ValueError(f"force_start, force_end have {np.size(force_start)}, {np.size(force_end)} "
                                     f"values for {x0.size} magnets; expected one per magnet (n >= 1)") from None
                x0, v = self._converted(position, speed)      # strided or non-float64 inputs: convert, retry
                fs = np.ascontiguousarray(force_start, dtype=float).ravel()
                fe = np.ascontiguousarray(force_end, dtype=float).ravel()
                key = x0.tobytes() + v.tobytes()
        self.stepper.step_features(s[0], s[1])

    def rail(self, position: ArrayLike, speed: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """(r m, ṙ m/s) under magnets at ``position`` now (the stepper's state): the package's rail
        readout (the guideway node publishes it; the monolithic run reads the same).

        Modal formulations: the state first, then the edges — the coefficients c = M_series w of
        Φ·q/l, Φ·q̇/l and z·q/l (one product), then the Chebyshev polynomials of the 2n footprint
        edges times c: r = [Φ(b) − Φ(a)]·q/l, ṙ = [Φ(b) − Φ(a)]·q̇/l + v_b z(b)/l − v_a z(a)/l with
        v_e = v while the edge is on the span (the transport term). Cheaper than the rows of
        :meth:`readout_rows` for one readout; equal to them to rounding (test_interface_jacobian).
        """
        if self._kernel is not None:
            x, v = self._magnets(position, speed)
            st = self.stepper
            out = np.empty(2 * x.size)
            try:
                self._kernel.interface_rail(self._plan, st.q, st.qdot, x, v, out)
            except ValueError:      # strided or non-float64 inputs: convert, retry (bad sizes raise again)
                x, v = self._converted(position, speed)
                out = np.empty(2 * x.size)
                self._kernel.interface_rail(self._plan, np.ascontiguousarray(st.q, dtype=float),
                                            np.ascontiguousarray(st.qdot, dtype=float), x, v, out)
            return out[: x.size], out[x.size:]
        w = np.concatenate([self.stepper.q, self.stepper.qdot])
        if self._series is None:
            r_rows, rate_rows = self.readout_rows(position, speed)
            return r_rows @ w, rate_rows @ w
        x = np.asarray(position, dtype=float).ravel()
        v = np.asarray(speed, dtype=float)
        if v.shape != x.shape:
            v = np.full(x.shape, v)
        deg = self._series.degree
        coefficients = (self._series.state_map @ w).reshape(3, deg)
        edges = np.concatenate([x + self._half[0], x + self._half[1]])
        # T_j at the (clipped) edges: the compiled recurrence gives T(e) − T(0); T_j(0 ↦ −1) = (−1)^j
        column = np.ones((2 * x.size, 1))
        t_edges = patch_features(np.zeros_like(column), edges[:, None], column, self.span, deg) + self._t_at_0[:deg]
        n = x.size
        # rear and front edges as two products of one shape: the same row goes through the same
        # BLAS kernel path, so a footprint wholly off the span (both edges clipped to one end)
        # reads exactly 0
        rear, front = t_edges[:n] @ coefficients.T, t_edges[n:] @ coefficients.T   # (n, 3) each
        on_rear = ((edges[:n] > 0.0) & (edges[:n] < self.span)) * v
        on_front = ((edges[n:] > 0.0) & (edges[n:] < self.span)) * v
        return (front[:, 0] - rear[:, 0],
                front[:, 1] - rear[:, 1] + on_front * front[:, 2] - on_rear * rear[:, 2])

    def _require_exact(self) -> None:
        if not self.exact:
            raise ValueError(f"integrator.method: {type(self.stepper).__name__} cannot take a strong coupling "
                             "step (it needs the exact discretisation's Φ, Γ0, Γ1); allowed: exact")
