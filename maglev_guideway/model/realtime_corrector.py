"""The guideway's side of the realtime (wall-clock) coupling with transport delays: the multi-step
rail forecast it publishes, the loads it applies by stamp, and the constitutive-law corrector.
numpy only, no ROS.

Why a forecast. In realtime mode both nodes step at dt on their own clocks and every message
arrives some steps late: the vehicle's loads d_v steps, the guideway's rail d_g steps. A
force computed from the rail it actually meets has to be known d_v steps before the guideway
applies it, and is computed from a rail d_g steps old: an explicit exchange under that delay
adds energy to the loop (``maglev-guideway stability --delay-steps``). The guideway is linear,
so it can tell the vehicle exactly what the rail will do for any forces the vehicle chooses:

    r_{m+h} = r̂_{m+h} + Σ_{j=1..h} S_{h,j} (F_{m+j} − F_m),      ṙ_{m+h} likewise with S'_{h,j}
    r̂_{m+h} = R_{m+h} ω_h,   ω_h = Φ ω_{h−1} + Γ0 U_{m+h−1} F_m + Γ1 U_{m+h} F_m,   ω_0 = w_m
    S_{h,j} = R_{m+h} P_{h,j},   P_{j,j} = Γ1 U_{m+j},   P_{j+1,j} = Φ P_{j,j} + Γ0 U_{m+j},
              P_{h,j} = Φ P_{h−1,j} (h > j + 1)

for h = 1..H (the horizon), with the exact first-order-hold step w_{k+1} = Φ w_k + Γ0 U_k F_k +
Γ1 U_{k+1} F_{k+1} of :mod:`.interface` (F_k the magnet forces at t_k, N, DOWNWARD positive;
U_k the load features of unit forces at the magnets' centres x_k = x_m + (k − m) v dt; R_k, R'_k
the footprint-mean readout rows of the rail and its total rate). r̂ is the free response with
the force held at F_m, S_{h,j} (m/N) and S'_{h,j} (m/(s·N)) are the Markov parameters (the
discrete impulse response at the interface) of the force at t_{m+j} on the rail at t_{m+h}.
H = 1 is :meth:`.interface.InterfaceJacobian.predict` (r̂_{m+1}, S = S_{1,1}): the lockstep
strong coupling's prediction. A vehicle that holds the forecast of t_m and knows the forces
the guideway applies up to t_{m+h} (those it sent itself) has the rail at t_{m+h} exactly: the
model-based dead-time compensation of O. J. M. Smith ("Closer control of loops with dead time",
Chem. Eng. Prog. 53 (1957) 217–219), here with the exact linear model of the plant, so the
delayed loop is the monolithic one (:mod:`maglev_guideway.vehicle.realtime`). With a rail
irregularity (:mod:`.rail`) rows h ≥ 1 include ū(x_{m+h}) and v·dū/dx, as the prediction does;
the blocks do not (the irregularity does not depend on the force).

The producer (:class:`RailForecaster`, every step at 1 kHz in realtime mode). A load reaches
the state through the loaded generalised coordinates only (Γ B = Γ_l B_l, the columns and rows
of the coordinates a load can reach), so with Z_k = B_l U_k (n_l × n) the definitions above read

    P_{h,j} = K_{h−j} Z_{m+j},   K_0 = Γ1_l,   K_1 = Φ Γ1_l + Γ0_l,   K_d = Φ K_{d−1} (d ≥ 2)
    S_{h,j} = R_{m+h} K_{h−j} Z_{m+j},   S'_{h,j} = R'_{m+h} K_{h−j} Z_{m+j}

with K_d (2N × n_l) fixed by the step: every block is one product of the rows of t_{m+h}, a
factor and the loads of t_{m+j}. The blocks depend on the magnets' positions at absolute times
only, so for magnets that move on by v·dt from one forecast to the next (x_{m+1+h} the same
points) the forecast of t_{m+1} shares all but its last row with that of t_m,

    S_{h,j}(m+1) = S_{h+1,j+1}(m),   h = 1..H−1,

(likewise S_{h,j}(m+s) = S_{h+s,j+s}(m) for a forecast s steps after the last: the guideway's
``realtime.forecast_every``), and a step needs U, R, R' of the far end x_{m+1+H} only (evaluated for several coming steps in
one call, as are the irregularity rows). The free response is the lifted form of its recursion
(the prediction matrices of model predictive control: J. M. Maciejowski, *Predictive Control
with Constraints*, Prentice Hall 2002, ch. 2),

    ω_h = Σ_{c=0..h} Φ^{h−c} C_c,   C_0 = w_m,   C_c = (Γ0 U_{m+c−1} + Γ1 U_{m+c}) F_m,

one product with the stacked powers Φ^0..Φ^H and one with a 0/1 selection instead of H
dependent matrix-vector products; r̂_{m+h}, ṙ̂_{m+h} are one batched product of the rows with ω.
Both are the definitions associated differently: equal to them to rounding.

A lockstep exchange of several steps (``lockstep.horizon``): the guideway publishes the forecast
of t_k with each request; the vehicle solves the steps t_k → … → t_{k+H} one after the other, each
strongly against r_{k+h}, ṙ_{k+h} above for the forces it has chosen before
(:class:`ForecastSteps`, which accumulates S_{h,j} (F_{k+j} − F_k) into the rows h ≥ j as each
force is chosen), and answers with all H forces at once; the guideway steps them (its exact
first-order-hold step each). The steps are those of H one-step strong exchanges, to rounding.
While the vehicle solves, the guideway builds the next forecast's magnet-dependent part
(:meth:`RailForecaster.prepare_track`: the magnets' positions at the plan's end are known).

Loads by stamp (:class:`LoadPlan`): the vehicle runs L steps ahead and sends the force for
t_{k+L+1}; the guideway steps t_k → t_{k+1} with the force varying linearly from the one it
applied at t_k to the loads stamped t_{k+1} (first-order hold, as the strong step), or, if those
have not arrived (a delay beyond the lead), to the newest loads stamped before (a hold).

Constitutive-law corrector (:func:`constitutive_end_force`), the guideway side of Schweizer,
Li & Lu, "Stabilized implicit co-simulation methods: solver coupling based on constitutive
laws", Arch. Appl. Mech. 85 (2015) 1559–1594: the vehicle sends with its end force F_v the rail
(r_v, ṙ_v) it assumed and the sensitivities D_r = ∂F/∂r (N/m), D_v = ∂F/∂ṙ (N·s/m) of
:func:`maglev_guideway.vehicle.strong.rail_end_sensitivities`; the guideway applies, implicitly
within its own step (r_{k+1} = r̂ + S (F − F_k)),

    F = F_v + D_r (r_{k+1} − r_v) + D_v (ṙ_{k+1} − ṙ_v)
    ⇔ (I − D_r S − D_v S') F = F_v + D_r (r̂ − S F_k − r_v) + D_v (ṙ̂ − S' F_k − ṙ_v).

It corrects the force's direct dependence on the rail, not the vehicle's state: ``stability``
shows that it lowers the growth of late loads but does not make them stable on the practically
undamped shipped guideway; it is kept as an analysed candidate (``--realtime-scheme law``).

SI units; deflections, rates and forces positive DOWNWARD.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..records import frozen_record
from .interface import InterfaceJacobian, RailPrediction
from .rail import RailUnderMagnets, with_irregularity
from .structure import FloatArray, loaded_coordinates

__all__ = ["MAX_FORECAST_NUMBERS", "ForecastSteps", "LoadPlan", "RailForecast", "RailForecaster", "capped_horizon",
           "constitutive_end_force", "vector_size"]


@dataclass(frozen=True)
class RailForecast:
    """What the rail under the magnets does over the next H steps from t_m, for any forces.

    Row 0 of ``rail``/``rate`` is the rail now (r_m, ṙ_m: the ``rail_at_magnets`` readout); row
    h ≥ 1 the free response r̂_{m+h}, ṙ̂_{m+h} with the force held at ``force`` = F_m. The Markov
    blocks S_{h,j} = ∂r_{m+h}/∂F_{m+j} and S'_{h,j} (n × n each; row: magnet read, column:
    force; module docstring) exist for 1 ≤ j ≤ h ≤ H only, and ``blocks`` holds just those, in
    the wire's order: ``blocks[pair(h, j)]`` = [S_{h,j}, S'_{h,j}] with pair(h, j) = h (h − 1)/2 +
    j − 1 (h = 1..H, j = 1..h), so :meth:`to_vector` is one copy and a row h of blocks (every j)
    is one slice. :attr:`sensitivity` and :attr:`rate_sensitivity` are the dense (H+1, H+1, n, n)
    grids, zero outside j ≤ h, built when first asked for.
    """

    time: float                  #: s, t_m
    dt: float                    #: s, step
    force: FloatArray            #: N, F_m: the force the guideway applies at t_m (n,)
    rail: FloatArray             #: m, (H+1, n): r_m, then r̂_{m+1..m+H}
    rate: FloatArray             #: m/s, (H+1, n): ṙ_m, then ṙ̂_{m+1..m+H}
    blocks: FloatArray           #: (H (H+1)/2, 2, n, n): [S_{h,j} m/N, S'_{h,j} m/(s·N)] at pair(h, j)
    position: FloatArray         #: m, (H+1, n): magnet centres at t_{m+h}

    @classmethod
    def from_dense(cls, *, time: float, dt: float, force: ArrayLike, rail: ArrayLike, rate: ArrayLike,
                   sensitivity: ArrayLike, rate_sensitivity: ArrayLike, position: ArrayLike) -> "RailForecast":
        """A forecast from the dense grids S, S' ((H+1, H+1, n, n); entries outside 1 ≤ j ≤ h ≤ H
        are not read): for a forecast computed some other way (a test's reference)."""
        s, sv = np.asarray(sensitivity, dtype=float), np.asarray(rate_sensitivity, dtype=float)
        h, j = pair_grid(s.shape[0] - 1)
        return cls(time=float(time), dt=float(dt), force=np.asarray(force, dtype=float),
                   rail=np.asarray(rail, dtype=float), rate=np.asarray(rate, dtype=float),
                   blocks=np.stack([s[h, j], sv[h, j]], axis=1), position=np.asarray(position, dtype=float))

    @property
    def horizon(self) -> int:
        """H, steps ahead."""
        return int(self.rail.shape[0]) - 1

    @property
    def count(self) -> int:
        """Number of magnets n."""
        return int(self.force.size)

    def _dense(self) -> FloatArray:
        big, n = self.horizon, self.count
        both = np.zeros((2, big + 1, big + 1, n, n))
        h, j = pair_grid(big)
        both[:, h, j] = self.blocks.transpose(1, 0, 2, 3)
        both.flags.writeable = False
        return both

    @functools.cached_property
    def sensitivity(self) -> FloatArray:
        """m/N, (H+1, H+1, n, n): S_{h,j}, zero outside 1 ≤ j ≤ h ≤ H (read-only)."""
        return self._dense()[0]

    @functools.cached_property
    def rate_sensitivity(self) -> FloatArray:
        """m/(s·N), (H+1, H+1, n, n): S'_{h,j}, zero outside 1 ≤ j ≤ h ≤ H (read-only)."""
        return self._dense()[1]

    def block(self, h: int, j: int) -> tuple[FloatArray, FloatArray]:
        """(S_{h,j}, S'_{h,j}), 1 ≤ j ≤ h ≤ H (views)."""
        both = self.blocks[pair(h, j)]
        return both[0], both[1]

    def blocks_of(self, h: int) -> tuple[list[FloatArray], list[FloatArray]]:
        """([S_{h,1} … S_{h,h}], [S'_{h,1} … S'_{h,h}]). Beyond the horizon (h > H) an
        extrapolation, not exact: shift-invariant in the lag h − j as a standing car's (the lag
        d < H from row H, S_{H,H−d}), linear in the lag beyond."""
        if h <= self.horizon:
            row = self.blocks[pair(h, 1): pair(h, 1) + h]
            return list(row[:, 0]), list(row[:, 1])
        lagged = [self._lagged(h - j) for j in range(1, h + 1)]
        return [b[0] for b in lagged], [b[1] for b in lagged]

    def _lagged(self, lag: int) -> FloatArray:
        """[S, S'] of the lag ``lag`` from row H (:meth:`blocks_of` beyond the horizon)."""
        big, b = self.horizon, self.blocks
        if lag < big:
            return b[pair(big, big - lag)]
        if big >= 2:
            return b[pair(big, 1)] + (lag - big + 1) * (b[pair(big, 1)] - b[pair(big, 2)])
        return b[pair(big, 1)]

    def rail_at(self, h: int, forces: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """(r m, ṙ m/s) at t_{m+h} if the guideway applies ``forces`` = F_{m+1..m+h} (N, (h, n)).
        h = 0: the rail now. h > H: extrapolated (:meth:`blocks_of`; the free response by its rate)."""
        if h < 0:
            raise ValueError(f"h = {h}: the forecast starts at t_m (h >= 0)")
        f = np.asarray(forces, dtype=float).reshape(h, self.count) - self.force
        big = self.horizon
        if h <= big:
            r, v = self.rail[h].copy(), self.rate[h].copy()
        else:
            r = self.rail[big] + self.rate[big] * ((h - big) * self.dt)
            v = self.rate[big].copy()
        if h == 0:
            return r, v
        if h <= big:         # Σ_j [S_{h,j}; S'_{h,j}] f_j as one product over (j, column): row h is one slice
            row = self.blocks[pair(h, 1): pair(h, 1) + h]
        else:
            row = np.stack([self._lagged(h - j) for j in range(1, h + 1)])
        both = np.einsum("jcab,jb->ca", row, f)
        r += both[0]
        v += both[1]
        return r, v

    def step_prediction(self, h: int, forces: ArrayLike) -> tuple[FloatArray, FloatArray, RailPrediction]:
        """The step t_{m+h−1} → t_{m+h} (h ≥ 1) as the strong coupling's inputs, given the forces
        F_{m+1..m+h−1} (N, (h−1, n)) before it: (r, ṙ at its start, the
        :class:`~.interface.RailPrediction` of its end with the force held at F_{m+h−1} and the
        sensitivity S_{h,h} to F_{m+h})."""
        if h < 1:
            raise ValueError(f"h = {h}: a step of the forecast ends at t_{{m+h}}, h >= 1")
        before = np.asarray(forces, dtype=float).reshape(h - 1, self.count)
        held = before[-1] if h > 1 else self.force
        r0, v0 = self.rail_at(h - 1, before)
        r1, v1 = self.rail_at(h, np.vstack([before, held]))
        big = self.horizon
        s_hh, sv_hh = self.block(h, h) if h <= big else tuple(self._lagged(0))
        position = self.position[h] if h <= big else self.position[big] + (h - big) * (self.position[big]
                                                                                      - self.position[big - 1])
        return r0, v0, RailPrediction(time=self.time + (h - 1) * self.dt, dt=self.dt, position=position,
                                      force=np.array(held), deflection=r1, rate=v1,
                                      sensitivity=s_hh, rate_sensitivity=sv_hh)

    def steps(self) -> "ForecastSteps":
        """The forecast's steps one after the other, for forces chosen step by step
        (:class:`ForecastSteps`)."""
        return ForecastSteps(self)

    def to_vector(self) -> FloatArray:
        """The forecast's numbers in one float64 vector (the wire layout): F_m (n); then r and ṙ
        rows h = 0..H (2 (H+1) n, r row then ṙ row); then for h = 1..H, j = 1..h the blocks
        S_{h,j} and S'_{h,j} row-major (2 n² each: ``blocks`` as it is). n = 10, H = 5: 3 130
        numbers."""
        n, big = self.count, self.horizon
        head = n + 2 * (big + 1) * n
        out = np.empty(vector_size(n, big))
        out[:n] = self.force
        rows = out[n:head].reshape(big + 1, 2, n)
        rows[:, 0], rows[:, 1] = self.rail, self.rate
        out[head:] = self.blocks.ravel()
        return out

    @classmethod
    def from_vector(cls, vector: ArrayLike, count: int, time: float, dt: float,
                    position: ArrayLike) -> "RailForecast":
        """The inverse of :meth:`to_vector` for ``count`` magnets, stamped ``time`` (s, t_m);
        ``position`` (m, (H+1, n)): the receiver's own kinematics (the vector has no positions).
        The forecast owns its arrays (``vector`` may be reused): every field is a view of one
        copy of the vector.

        Raises:
            ValueError: the size is not that of a forecast of ``count`` magnets.
        """
        v = np.array(vector, dtype=float).ravel()
        n = int(count)
        big = horizon_of(n, v.size)
        if big is None:
            raise ValueError(f"rail forecast of {v.size} numbers is not one of {n} magnets "
                             f"(sizes {vector_size(n, 1)}, {vector_size(n, 2)}, ... for H = 1, 2, ...)")
        start = n + 2 * (big + 1) * n
        rows = v[n:start].reshape(big + 1, 2, n)
        return frozen_record(cls, time=float(time), dt=float(dt), force=v[:n], rail=rows[:, 0], rate=rows[:, 1],
                             blocks=v[start:].reshape(big * (big + 1) // 2, 2, n, n),
                             position=np.asarray(position, dtype=float).reshape(big + 1, n))


class ForecastSteps:
    """The steps t_m → t_{m+1} → … → t_{m+H} of a :class:`RailForecast` taken in order, the end
    force of each chosen before the next is asked for (a lockstep load plan: the vehicle solves
    each step strongly against the forecast). The same inputs as :meth:`RailForecast.step_prediction`
    with the forces chosen so far, built incrementally: rows h ≥ j of the rail accumulate
    S_{h,j} (F_{m+j} − F_m) once F_{m+j} is chosen, so a step costs one product of the blocks of
    one column instead of the sum over all earlier forces (equal to rounding).

    Args:
        forecast: the forecast of t_m.
    """

    def __init__(self, forecast: RailForecast) -> None:
        self.forecast = forecast
        self._rail = np.array(forecast.rail)       # rows h: r̂_{m+h} + Σ_{j chosen} S_{h,j} (F_{m+j} − F_m)
        self._rate = np.array(forecast.rate)
        self._held = forecast.force                # F_{m+h−1} of the coming step h
        self.done = 0                              #: steps whose end force is chosen

    def next(self) -> tuple[FloatArray, FloatArray, RailPrediction]:
        """(r m, ṙ m/s at the start of step h = done + 1, its :class:`~.interface.RailPrediction`
        with the force held at F_{m+h−1} and the sensitivity S_{h,h} to F_{m+h}).

        Raises:
            ValueError: every step of the horizon is done.
        """
        f = self.forecast
        h = self.done + 1
        if h > f.horizon:
            raise ValueError(f"the forecast's {f.horizon} steps are done")
        s, sv = f.block(h, h)
        d = self._held - f.force
        return self._rail[h - 1].copy(), self._rate[h - 1].copy(), RailPrediction(
            time=f.time + (h - 1) * f.dt, dt=f.dt, position=f.position[h], force=np.array(self._held),
            deflection=self._rail[h] + s @ d, rate=self._rate[h] + sv @ d, sensitivity=s, rate_sensitivity=sv)

    def choose(self, force: ArrayLike) -> None:
        """F_{m+h} (N) of the step h just solved: the rows h .. H take it in."""
        f = self.forecast
        j = self.done + 1
        end = np.asarray(force, dtype=float)
        both = f.blocks[column_pairs(f.horizon, j)] @ (end - f.force)     # (H − j + 1, 2, n): rows h = j..H
        self._rail[j:] += both[:, 0]
        self._rate[j:] += both[:, 1]
        self._held = end.copy()
        self.done = j


def vector_size(count: int, horizon: int) -> int:
    """Numbers in :meth:`RailForecast.to_vector` for n magnets and horizon H:
    n + 2 (H+1) n + H (H+1) n²."""
    n, big = int(count), int(horizon)
    return n + 2 * (big + 1) * n + big * (big + 1) * n * n


#: Numbers at most in one forecast message (256 KiB of float64). A lockstep forecast of the
#: 3-car train (30 magnets) over 10 steps is 99 690 numbers, 797 KB: over loopback DDS it was lost
#: at every resend and the exchange stalled; 27 390 (H = 5, 219 KB) went through every time.
MAX_FORECAST_NUMBERS = 32_768


def capped_horizon(count: int, horizon: int) -> int:
    """The horizon a forecast of ``count`` magnets is sent with: the largest h ≤ ``horizon`` whose
    :meth:`RailForecast.to_vector` holds at most :data:`MAX_FORECAST_NUMBERS` numbers (at least 1)."""
    h = max(1, int(horizon))
    while h > 1 and vector_size(count, h) > MAX_FORECAST_NUMBERS:
        h -= 1
    return h


@functools.lru_cache(maxsize=64)
def horizon_of(count: int, size: int) -> int | None:
    """H ≥ 1 of a :meth:`RailForecast.to_vector` of ``size`` numbers for ``count`` magnets, or None."""
    big = next((h for h in range(0, 64) if vector_size(count, h) == size), None)
    return None if big is None or big < 1 else big


def pair(h: int, j: int) -> int:
    """Index of the block (h, j), 1 ≤ j ≤ h, in :attr:`RailForecast.blocks` (the wire's order:
    h = 1..H, j = 1..h): h (h − 1)/2 + j − 1."""
    return h * (h - 1) // 2 + j - 1


@functools.lru_cache(maxsize=16)
def pair_grid(horizon: int) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """(h, j) of the blocks of horizon H in :attr:`RailForecast.blocks`' order (read-only, cached)."""
    h, j = np.tril_indices(horizon)
    h, j = h + 1, j + 1
    h.flags.writeable = j.flags.writeable = False
    return h, j


@functools.lru_cache(maxsize=256)
def column_pairs(horizon: int, j: int) -> NDArray[np.intp]:
    """Indices of the blocks (h, j), h = j..H, of one column j in :attr:`RailForecast.blocks`
    (read-only, cached)."""
    out = np.array([pair(h, j) for h in range(j, horizon + 1)], dtype=np.intp)
    out.flags.writeable = False
    return out


def magnet_arrays(position: ArrayLike, speed: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """(x, v): the magnets' centres (m) as a contiguous float64 vector, and their speeds (m/s, a
    scalar or one per magnet) as one of the same length."""
    x = np.ascontiguousarray(position, dtype=float).ravel()
    return x, np.ascontiguousarray(np.broadcast_to(np.asarray(speed, dtype=float), x.shape))


#: Default of :class:`RailForecaster`'s ``ahead``: steps of far-end operators per evaluation.
AHEAD_STEPS = 8
_EPS32 = 32.0 * float(np.finfo(float).eps)


class _Track:
    """The magnet-dependent part of a forecast, kept for the next one (:class:`RailForecaster`).

    Buffers indexed by absolute step, slot i ↔ t_{base+i}: ``rows[i]`` = [R; R'] at x_{base+i}
    (2n × 2N), ``z[i]`` = B_l U_{base+i} (n_l × n), ``hold_t[i]`` = (Γ0 U_{base+i−1} +
    Γ1 U_{base+i})ᵀ (n × 2N), ``offset[i]`` = (ū, v·dū/dx) at x_{base+i} (2 × n); the forecast
    of t_m reads the window ``start .. start+H−1`` (t_{m+1..m+H}), ``filled`` slots are set
    (2 H + ``ahead`` slots in all).
    ``blocks`` = [S_{h,j}, S'_{h,j}] (pairs, 2, n, n, :attr:`RailForecast.blocks`' order) and
    ``xs`` = x_{m+h} (H+1, n) of the forecast of t_m.
    """

    __slots__ = ("horizon", "count", "speed", "speed_key", "lead", "rows", "z", "hold_t", "offset", "start",
                 "filled", "blocks", "xs", "key", "next", "next_key", "slack")

    horizon: int
    count: int
    speed: FloatArray
    speed_key: bytes
    lead: FloatArray
    rows: FloatArray
    z: FloatArray
    hold_t: FloatArray
    offset: FloatArray | None
    start: int
    filled: int
    blocks: FloatArray
    xs: FloatArray
    key: bytes
    next: FloatArray
    next_key: bytes
    slack: float


class _Horizon:
    """What depends on the horizon H only: the stacked powers [Φ^0ᵀ … Φ^Hᵀ] (2N × (H+1) 2N) and
    the 0/1 selection (H × (H+1)²) of c + p = h of the lifted free response, the block factors
    [K_{H−1} … K_0] (2N × H n_l), and the (h, j) of the blocks 1 ≤ j ≤ h ≤ H (in
    :attr:`RailForecast.blocks`' order) with the index H − (h − j) − 1 of K_{h−j} among those
    factors."""

    __slots__ = ("horizon", "powers", "select", "factors", "h", "j", "k", "_new", "_kept")

    def __init__(self, phi: FloatArray, g0_l: FloatArray, g1_l: FloatArray, horizon: int) -> None:
        big, two_n = horizon, phi.shape[0]
        self.horizon = big
        powers = [np.eye(two_n)]
        for _ in range(big):
            powers.append(powers[-1] @ phi)
        self.powers = np.ascontiguousarray(np.hstack([a.T for a in powers]))
        c, p = np.divmod(np.arange((big + 1) ** 2), big + 1)
        self.select = (c + p == np.arange(1, big + 1)[:, None]).astype(float)
        factors = [g1_l]                                    # K_0 = Γ1_l
        if big > 1:
            factors.append(phi @ g1_l + g0_l)               # K_1 = Φ Γ1_l + Γ0_l
        while len(factors) < big:
            factors.append(phi @ factors[-1])               # K_d = Φ K_{d−1}
        self.factors = np.ascontiguousarray(np.hstack(factors[::-1]))
        h, j = np.tril_indices(big)
        self.h, self.j = h, j                              # h − 1, j − 1 (0-based)
        self.k = big - (h - j) - 1
        self._new: dict[int, tuple[NDArray[np.intp], ...]] = {}
        self._kept: dict[int, NDArray[np.intp]] = {}

    def new_rows(self, steps: int) -> tuple[NDArray[np.intp], ...]:
        """After an advance by ``steps`` = s: (the new rows h − 1 = H − s .. H − 1, then the (h − 1,
        j − 1, K index) of their blocks 1 ≤ j ≤ h), 0-based as ``h``, ``j``, ``k``."""
        got = self._new.get(steps)
        if got is None:
            new = self.h >= self.horizon - steps
            got = self._new[steps] = (np.arange(self.horizon - steps, self.horizon), self.h[new], self.j[new],
                                      self.k[new])
        return got

    def kept_pairs(self, steps: int) -> NDArray[np.intp]:
        """After an advance by ``steps`` = s: for each block (h, j), h ≤ H − s, in the blocks'
        order (the head of the new blocks; the rows h > H − s of :meth:`new_rows` are the tail),
        the index of the block (h + s, j + s) of the previous forecast."""
        got = self._kept.get(steps)
        if got is None:
            keep = self.h < self.horizon - steps
            got = self._kept[steps] = np.array([pair(h + 1 + steps, j + 1 + steps)
                                                for h, j in zip(self.h[keep], self.j[keep])], dtype=np.intp)
        return got


class RailForecaster:
    """Builds :class:`RailForecast` from the state of a guideway's exact stepper.

    Incremental (module docstring, "The producer"): when the magnets of a call are those of the
    previous one advanced by s·v·dt, 1 ≤ s ≤ min(H, ``ahead``) (a forecast every step or every s;
    to rounding: |x − (x_prev + s v dt)| ≤ 32 ε (max |x_{m+H}| + ``ahead`` max |v| dt + 1 m), ε
    the float64 epsilon), at the same speeds and horizon, only the far ends t_{m+H+1..m+H+s} are
    new and the rest is the previous forecast's, shifted by s; otherwise (the first call, a change of speed or
    horizon, a jump of the magnets) everything is built (the full build). Equal to the full build
    to rounding (1e-12 of each block's and each row's largest value: test_realtime_forecast.py).
    The same magnets again (a standing car) reuse everything that depends on them.

    The ``blocks`` and the ``position`` of a forecast are read-only: the forecaster builds the
    next forecast from them (and a standing car's forecasts share them).

    Args:
        interface: the guideway's rail under the magnets (:class:`~.rail.RailUnderMagnets`: the
            irregularity ū, v·dū/dx at x_{m+h} is added to the free response, as its ``predict``
            adds it; or a bare :class:`~.interface.InterfaceJacobian`). Its stepper must be
            exact: the forecast needs Φ, Γ0, Γ1.
        incremental: False: the full build at every new set of magnets (the reference of the
            incremental producer).
        ahead: far-end operators are evaluated for this many coming steps at once (one call of
            :meth:`~.interface.InterfaceJacobian.operators`; used while the car moves evenly).

    Raises:
        ValueError: the stepper is not exact (names ``integrator.method``); ``ahead`` < 1.
    """

    def __init__(self, interface: InterfaceJacobian | RailUnderMagnets, incremental: bool = True,
                 ahead: int = AHEAD_STEPS) -> None:
        if not interface.exact:
            raise ValueError("integrator.method: the rail forecast needs the exact discretisation's Φ, Γ0, Γ1; "
                             "allowed: exact")
        if not (isinstance(ahead, (int, np.integer)) and ahead >= 1):
            raise ValueError(f"ahead = {ahead!r} steps; allowed: an integer >= 1")
        self.interface = interface
        self.incremental = bool(incremental)
        self.ahead = int(ahead)
        d = interface.stepper.discretisation
        b = interface.guideway.load_input
        loaded = loaded_coordinates(b)                      # Γ B = Γ_l B_l (the loaded coordinates)
        self._phi = d.Phi
        self._g0_l, self._g1_l = d.Gamma_force0[:, loaded], d.Gamma_force1[:, loaded]
        self._b_l_t = np.ascontiguousarray(b[loaded].T)                  # B_lᵀ (n_features × n_l)
        self._g0_l_t = np.ascontiguousarray(self._g0_l.T)                # Γ0_lᵀ (n_l × 2N)
        self._g1_l_t = np.ascontiguousarray(self._g1_l.T)
        self._dt = float(interface.dt)
        self._irregularity = getattr(interface, "irregularity", None)
        self._track: _Track | None = None
        self._horizons: dict[int, _Horizon] = {}
        self.builds = 0       #: full builds of the magnet-dependent part
        self.advances = 0     #: incremental ones (the far end only)
        self.far_end_steps = 0  #: steps whose operators (U, R, R') were evaluated, builds included

    # ------------------------------------------------------------------ the magnet-dependent part
    def _of_horizon(self, horizon: int) -> _Horizon:
        got = self._horizons.get(horizon)
        if got is None:
            got = self._horizons[horizon] = _Horizon(self._phi, self._g0_l, self._g1_l, horizon)
        return got

    def _operators(self, x: FloatArray, v: FloatArray, horizon: int) -> _Track:
        """The track of the forecast for magnets at ``x`` moving at ``v``: the kept one (same
        magnets), advanced by s ≤ min(H, ``ahead``) steps (the magnets advanced by s·v·dt: a
        forecast every step, or every few), else built."""
        t = self._track
        key, speed_key = x.tobytes(), v.tobytes()
        if t is not None and t.horizon == horizon and t.speed_key == speed_key and t.count == x.size:
            if key == t.key:
                return t
            steps = self._steps_on(t, x, key) if self.incremental else 0
            if steps:
                self._advance(t, x, key, steps)
                return t
        self._track = t = self._build(x, v, horizon)
        return t

    def _steps_on(self, t: _Track, x: FloatArray, key: bytes) -> int:
        """s (1 ≤ s ≤ min(H, ``ahead``)) if ``x`` is the kept forecast's magnets x_{m+s} (to the
        slack: |x − x_{m+s}| ≤ ``slack``), else 0."""
        if key == t.next_key:
            return 1
        for steps in range(1, min(t.horizon, self.ahead) + 1):
            if float(np.abs(x - t.xs[steps]).max()) <= t.slack:
                return steps
        return 0

    def _far_end(self, t: _Track, slot: int, x: FloatArray, steps: int) -> None:
        """Slots ``slot .. slot+steps−1`` of ``t``, the steps whose magnets are at x + (i + 1) v dt
        (i = 0 .. steps−1): one evaluation of the interface's operators at the ``steps``·n
        footprints x + i v dt (U before and after the step, R and R' after)."""
        n, two_n, nl = x.size, self._phi.shape[0], self._b_l_t.shape[1]
        v = t.speed
        at = x[None, :] + v[None, :] * (np.arange(steps, dtype=float)[:, None] * self._dt)     # (steps, n)
        _, u0, u1, r1, rr1 = self.interface.operators(at.ravel(), np.tile(v, steps))
        end = slot + steps
        zt = np.empty(((steps + 1) * n, nl))                # (B_l U)ᵀ at the slot before, then each slot
        np.matmul(u0[:, :n].T, self._b_l_t, out=zt[:n])
        np.matmul(u1.T, self._b_l_t, out=zt[n:])
        t.z[slot:end] = zt[n:].reshape(steps, n, nl).transpose(0, 2, 1)
        hold = t.hold_t[slot:end].reshape(steps * n, two_n)
        np.matmul(zt[: steps * n], self._g0_l_t, out=hold)
        hold += zt[n:] @ self._g1_l_t
        t.rows[slot:end, :n] = r1.reshape(steps, n, two_n)
        t.rows[slot:end, n:] = rr1.reshape(steps, n, two_n)
        if t.offset is not None:           # the rail under the magnets: + ū, + v·dū/dx (model/rail.py)
            zero = np.zeros((steps, n))
            t.offset[slot:end, 0], t.offset[slot:end, 1] = with_irregularity(
                self._irregularity, at + v[None, :] * self._dt, np.broadcast_to(v, at.shape), zero, zero)
        t.filled = end
        self.far_end_steps += steps

    def _build(self, x: FloatArray, v: FloatArray, horizon: int) -> _Track:
        """The full build: one evaluation of the operators for the H·n footprints x_{m..m+H−1},
        then S_{h,j} = [R; R']_{m+h} K_{h−j} Z_{m+j} for all 1 ≤ j ≤ h ≤ H in two products."""
        big, n, two_n, nl = horizon, x.size, self._phi.shape[0], self._b_l_t.shape[1]
        size = 2 * big + self.ahead       # a window, the far ends of up to H − 1 steps past it, ``ahead`` more
        t = _Track()
        t.horizon, t.count, t.speed, t.speed_key = big, n, v.copy(), v.tobytes()
        t.lead = t.speed[None, :] * (np.arange(big + 1, dtype=float)[:, None] * self._dt)     # v·h dt
        t.rows, t.z = np.empty((size, 2 * n, two_n)), np.empty((size, nl, n))
        t.hold_t = np.empty((size, n, two_n))
        t.offset = None if self._irregularity is None else np.empty((size, 2, n))
        t.start = 0
        self._far_end(t, 0, x, big)
        of = self._of_horizon(big)
        rk = np.matmul(t.rows[:big], of.factors).reshape(big, 2 * n, big, nl)     # [R; R']_{m+h} K_d
        t.blocks = np.matmul(rk[of.h, :, of.k], t.z[of.j]).reshape(-1, 2, n, n)   # (pairs, [S; S'], n, n)
        t.blocks.flags.writeable = False
        self._set_magnets(t, x, x.tobytes())
        self._set_slack(t)
        self.builds += 1
        return t

    def _refill(self, t: _Track) -> None:
        """The slots from the current window on (the window and the far ends evaluated after it)
        to slots 0 .., then the far ends of the next ``ahead`` steps after them: each far end is
        evaluated once, whether the forecasts come every step or every s ≤ H steps. Slot i is
        then t_{m+1+i}, so the first new one has the magnets before it at x_m + i v dt."""
        if t.start:
            kept = t.filled - t.start
            for buf in (t.rows, t.z, t.hold_t) + (() if t.offset is None else (t.offset,)):
                buf[:kept] = buf[t.start: t.filled]
            t.start, t.filled = 0, kept
        self._far_end(t, t.filled, t.xs[0] + t.speed * (t.filled * self._dt), self.ahead)
        self._set_slack(t)

    def _set_slack(self, t: _Track) -> None:
        """The slack of the comparison of the magnets with x_prev + v·dt: 32 ε of the largest
        |x| until the next evaluation of far ends, + 1 m."""
        reach = float(np.abs(t.xs[-1]).max()) + float(np.abs(t.speed).max()) * self.ahead * self._dt
        t.slack = _EPS32 * (reach + 1.0)

    def _advance(self, t: _Track, x: FloatArray, key: bytes, steps: int = 1) -> None:
        """t_m → t_{m+s} (s = ``steps`` ≤ min(H, ``ahead``)): S_{h,j}(m+s) = S_{h+s,j+s}(m) for
        h ≤ H − s; the rows h > H − s from their far ends, S_{h,j} = [R; R']_{m+s+h} K_{h−j}
        Z_{m+s+j} (1 ≤ j ≤ h), in one batched product."""
        big, n, nl = t.horizon, t.count, self._b_l_t.shape[1]
        if t.start + steps + big - 1 >= t.filled:     # no far end of t_{m+s+H} yet
            self._refill(t)
        t.start += steps
        of = self._of_horizon(big)
        rows, h, j, k = of.new_rows(steps)            # 0-based: new row h − 1, its j − 1, K_{h−j}'s index
        rk = (t.rows[t.start + rows] @ of.factors).reshape(rows.size, 2 * n, big, nl)
        kept = of.kept_pairs(steps)
        blocks = np.empty(t.blocks.shape)
        np.take(t.blocks, kept, axis=0, out=blocks[:kept.size])                          # S_{h+s,j+s}(m)
        np.matmul(rk[h - (big - steps), :, k], t.z[t.start + j], out=blocks[kept.size:].reshape(-1, 2 * n, n))
        blocks.flags.writeable = False
        t.blocks = blocks
        self._set_magnets(t, x, key)
        self.advances += steps

    def _set_magnets(self, t: _Track, x: FloatArray, key: bytes) -> None:
        """The forecast's magnets x_{m+h} (read-only: the next call compares with them)."""
        t.key = key
        t.xs = x[None, :] + t.lead
        t.xs.flags.writeable = False
        t.next = t.xs[1]
        t.next_key = t.next.tobytes()

    def prepare(self, steps: int = 1) -> None:
        """Evaluate now the far-end operators the next forecast needs if the magnets move on by
        ``steps``·v·dt (one evaluation every ``ahead`` steps, otherwise inside :meth:`forecast`):
        for a realtime step, called after the forecast is published, in the time before the next
        step, it keeps that evaluation out of the next forecast's latency. Nothing to do for a
        standing car, before the first forecast, or while not ``incremental``."""
        t = self._track
        if (t is not None and self.incremental and t.start + steps + t.horizon - 1 >= t.filled
                and t.speed.any()):
            self._refill(t)

    def prepare_track(self, position: ArrayLike, speed: ArrayLike, horizon: int) -> None:
        """Build now the magnet-dependent part of a coming forecast (its operators and blocks) for
        magnets at ``position`` (m) moving at ``speed`` (m/s) over ``horizon`` steps: a later
        :meth:`forecast` for exactly these magnets (the same floats), speeds and horizon only adds
        the free response. The lockstep guideway calls it after each forecast it publishes, for
        the magnets at the end of the plan it asked for, while the controller solves that plan."""
        self._operators(*magnet_arrays(position, speed), int(horizon))

    # ------------------------------------------------------------------ the forecast
    def forecast(self, position: ArrayLike, speed: ArrayLike, force: ArrayLike, horizon: int) -> RailForecast:
        """The forecast over ``horizon`` steps (H ≥ 1) for magnets at ``position`` (m, centres at
        t_m = the stepper's time) moving at ``speed`` (m/s), the guideway applying ``force``
        (N, F_m) at t_m, from the stepper's current state.

        Raises:
            ValueError: horizon < 1; ``force`` not one value per magnet.
        """
        if not (isinstance(horizon, (int, np.integer)) and horizon >= 1):
            raise ValueError(f"horizon = {horizon!r}; allowed: an integer >= 1 (steps)")
        big = int(horizon)
        if type(position) is np.ndarray and position.dtype == np.float64 and position.ndim == 1 \
                and position.flags.c_contiguous:
            x = position
        else:
            x = np.ascontiguousarray(position, dtype=float).ravel()
        if type(speed) is np.ndarray and speed.shape == x.shape and speed.dtype == np.float64 \
                and speed.flags.c_contiguous:
            v = speed
        else:
            v = np.ascontiguousarray(np.broadcast_to(np.asarray(speed, dtype=float), x.shape))
        f = np.array(force, dtype=float).ravel()
        if f.size != x.size:
            raise ValueError(f"force has {f.size} values for {x.size} magnets; expected one per magnet")
        t = self._operators(x, v, big)
        of = self._horizons[big]
        st = self.interface.stepper
        r0, v0 = self.interface.rail(x, v)
        window = slice(t.start, t.start + big)
        # the free response, lifted: C = [w_m; d_1..d_H], d_h = (Γ0 U_{m+h−1} + Γ1 U_{m+h}) F_m,
        # ω_h = Σ_{c ≤ h} Φ^{h−c} C_c; then r̂_h, ṙ̂_h = [R; R']_{m+h} ω_h in one batched product
        q = st.q
        c = np.empty((big + 1, 2 * q.size))
        np.concatenate((q, st.qdot), out=c[0])
        np.matmul(f, t.hold_t[window], out=c[1:])
        omega = of.select @ (c @ of.powers).reshape((big + 1) ** 2, c.shape[1])    # (H, 2N)
        rows = np.empty((big + 1, 2, x.size))                                       # [r_h; ṙ_h], h = 0..H
        np.concatenate((r0, v0), out=rows[0].reshape(2 * x.size))
        np.matmul(t.rows[window], omega[:, :, None], out=rows[1:].reshape(big, 2 * x.size, 1))
        if t.offset is not None:
            rows[1:] += t.offset[window]
        return frozen_record(RailForecast, time=float(st.time), dt=float(st.dt), force=f, rail=rows[:, 0],
                             rate=rows[:, 1], blocks=t.blocks, position=t.xs)


class LoadPlan:
    """The vehicle's loads as the guideway applies them in realtime: by stamp (step index).

    The guideway steps t_k → t_{k+1} from the force it applied at t_k to :meth:`end_force` (k+1):
    the loads stamped t_{k+1} when they have arrived, else the newest loads stamped before
    t_{k+1} (a hold: a delay beyond the vehicle's lead), else the force at t_k.

    Args:
        keep: steps of loads kept before the current one (older ones are dropped).
    """

    def __init__(self, keep: int = 64) -> None:
        self._loads: dict[int, FloatArray] = {}
        self.keep = int(keep)
        self.on_time = 0     #: end forces found at their stamp
        self.held = 0        #: end forces taken from an older stamp (late loads)

    def add(self, step: int, force: ArrayLike) -> None:
        """The loads stamped t_step (N per magnet) have arrived. At most 4·keep are kept (the
        oldest go first): loads stamped far ahead of the guideway's step (its schedule skipped)
        must not pile up. The dict is kept in step order, so that the node's loads, which come in
        order (it rejects older stamps as ``stamp_order``), cost O(1) each."""
        step = int(step)
        in_order = not self._loads or step >= next(reversed(self._loads))
        self._loads[step] = np.asarray(force, dtype=float).copy()
        if not in_order:
            self._loads = dict(sorted(self._loads.items()))
        while len(self._loads) > 4 * self.keep:
            del self._loads[next(iter(self._loads))]

    def end_force(self, step: int, current: ArrayLike) -> FloatArray:
        """N, the force at t_step (the end of the step t_{step−1} → t_step); ``current``: the
        force applied at t_{step−1} (used when no loads stamped ≤ t_step have arrived)."""
        found = self._loads.get(int(step))
        if found is not None:
            self.on_time += 1
        else:
            older = [k for k in self._loads if k < step]
            self.held += 1
            found = self._loads[max(older)] if older else np.asarray(current, dtype=float)
        loads = self._loads                 # in step order (add): the oldest first
        while loads and next(iter(loads)) < step - self.keep:
            del loads[next(iter(loads))]
        return np.array(found)

    def pending(self) -> list[int]:
        """The stamps (steps) of the loads kept, in order."""
        return list(self._loads)

    def force(self, step: int) -> FloatArray:
        """N, a copy of the loads stamped t_step (KeyError: none kept)."""
        return self._loads[int(step)].copy()


def constitutive_end_force(prediction: RailPrediction, force_v: ArrayLike, rail_v: ArrayLike,
                           rate_v: ArrayLike, d_r: ArrayLike, d_v: ArrayLike) -> FloatArray:
    """N, the end force F_{k+1} of the guideway's step under the vehicle's linear force law
    (module docstring): F = F_v + D_r (r_{k+1} − r_v) + D_v (ṙ_{k+1} − ṙ_v), solved together
    with the guideway's own affine rail ``prediction`` (r̂, ṙ̂, S, S' with the force F_k held).
    ``force_v`` (N), ``rail_v`` (m), ``rate_v`` (m/s): the vehicle's end force and the rail it
    assumed; ``d_r`` (N/m), ``d_v`` (N·s/m): its sensitivities (n × n)."""
    dr, dv = np.asarray(d_r, dtype=float), np.asarray(d_v, dtype=float)
    p = prediction
    n = p.count
    jac = np.eye(n) - dr @ p.sensitivity - dv @ p.rate_sensitivity
    rhs = (np.asarray(force_v, dtype=float) + dr @ (p.deflection - p.sensitivity @ p.force - np.asarray(rail_v))
           + dv @ (p.rate - p.rate_sensitivity @ p.force - np.asarray(rate_v)))
    out = np.linalg.solve(jac, rhs)
    if not np.all(np.isfinite(out)):
        raise ValueError("constitutive_end_force: non-finite force (I − D_r S − D_v S' singular, or the law is)")
    return out
