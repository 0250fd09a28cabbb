"""The rail forecast over a line of jointed spans: one :class:`~.realtime_corrector.RailForecaster`
per span the magnets touch, summed. numpy only, no ROS.

On a jointed line (``rail.continuity: jointed``, :mod:`.line`) the spans are independent: span g
has its own state w_g = [q_g; q̇_g] and exact step w_g ← Φ w_g + Γ0 U_g(x_k) F_k + Γ1 U_g(x_{k+1})
F_{k+1}, where U_g are the load features of the footprints clipped to span g (zero for a magnet
off it), and the rail under a magnet is the sum over the spans of the readouts of its footprint
clipped to each, r = Σ_g R_g(x) w_g (:class:`~.line.LineInterface`). Every term of the forecast
of :mod:`.realtime_corrector` is linear in these sums, so the forecast of the line is the sum of
the spans' forecasts,

    r̂_{m+h} = Σ_g r̂^g_{m+h},     S_{h,j} = Σ_g S^g_{h,j},     (and ṙ̂, S' likewise),

each span's that of its own state and of the magnets whose footprints touch it at some step of
the horizon (their rows and features are zero on the steps they are off it; two magnets that
never share a span have S_{h,j}[a, b] = 0). The irregularity under the magnets (ū, v·dū/dx,
:mod:`.rail`) does not depend on the spans: it is added once, to every row h = 0..H.

Each span's forecaster keeps its incremental track (:class:`~.realtime_corrector.RailForecaster`)
while the magnets touching it stay the same; when a footprint crosses a joint the membership of
a span changes and that span's forecast is built afresh. Forecasters of spans the magnets have
left are dropped. A line of one segment (a single span, or a continuous rail modelled as one
segment) is the plain :class:`~.realtime_corrector.RailForecaster`: :func:`rail_forecaster`
chooses.

SI units; deflections, rates and forces positive DOWNWARD.
"""
from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..records import frozen_record
from .interface import InterfaceJacobian
from .line import LineInterface
from .rail import RailUnderMagnets, with_irregularity
from .realtime_corrector import AHEAD_STEPS, RailForecast, RailForecaster, magnet_arrays

__all__ = ["LineForecaster", "rail_forecaster"]


class LineForecaster:
    """Builds :class:`~.realtime_corrector.RailForecast` for magnets over a line of several
    jointed spans (module docstring), with the API of
    :class:`~.realtime_corrector.RailForecaster` (``forecast``, ``prepare``, ``prepare_track``).

    Args:
        interface: the line's rail under the magnets (:class:`~.rail.RailUnderMagnets` over a
            :class:`~.line.LineInterface`, or the bare LineInterface). Its stepper must be exact.
        ahead: as :class:`~.realtime_corrector.RailForecaster`'s, for each span.

    Raises:
        TypeError: not the readout of a line.
        ValueError: the stepper is not exact (names ``integrator.method``).
    """

    def __init__(self, interface: RailUnderMagnets | LineInterface, ahead: int = AHEAD_STEPS) -> None:
        line = getattr(interface, "structure", interface)
        if not isinstance(line, LineInterface):
            raise TypeError(f"LineForecaster reads a line (LineInterface), not {type(line).__name__}")
        if not line.exact:
            raise ValueError("integrator.method: the rail forecast needs the exact discretisation's Φ, Γ0, Γ1; "
                             "allowed: exact")
        self.interface = interface
        self._line = line
        self._irregularity = getattr(interface, "irregularity", None)
        self.ahead = int(ahead)
        self._spans: dict[int, RailForecaster] = {}
        self._dropped_builds = 0
        self._dropped_advances = 0
        #: the last (x, v, H) and its groups (:meth:`_groups`)
        self._last_groups: tuple[tuple[bytes, bytes, int], list[tuple[int, Any, np.ndarray]]] | None = None

    @property
    def builds(self) -> int:
        """Full builds of a span's magnet-dependent part, over every span so far."""
        return self._dropped_builds + sum(fc.builds for fc in self._spans.values())

    @property
    def advances(self) -> int:
        """Incremental steps of a span's track, over every span so far."""
        return self._dropped_advances + sum(fc.advances for fc in self._spans.values())

    def _span(self, segment: int) -> RailForecaster:
        """The forecaster of span ``segment`` (made on first use: over an InterfaceJacobian of
        that span's view of the line's state)."""
        fc = self._spans.get(segment)
        if fc is None:
            ij = InterfaceJacobian(self._line.stepper.segment(segment), self._line.length)
            fc = self._spans[segment] = RailForecaster(ij, ahead=self.ahead)
        return fc

    def _groups(self, x: np.ndarray, v: np.ndarray, horizon: int) -> list[tuple[int, Any, np.ndarray]]:
        """(span, magnet indices, local centres) of every span a footprint touches from t_m to t_{m+H};
        the forecasters of the other spans are dropped (the magnets have left them). The last
        answer is kept: a lockstep forecast asks for the groups of its prepare_track (the line's
        own cache holds the strong steps' in between)."""
        key = (x.tobytes(), v.tobytes(), horizon)
        if self._last_groups is not None and self._last_groups[0] == key:
            return self._last_groups[1]
        groups = self._line.groups(x, v, horizon * self._line.dt)
        self._last_groups = (key, groups)
        touched = {g for g, _, _ in groups}
        for g in [g for g in self._spans if g not in touched]:
            fc = self._spans.pop(g)
            self._dropped_builds += fc.builds
            self._dropped_advances += fc.advances
        return groups

    def prepare(self, steps: int = 1) -> None:
        """Each span's :meth:`~.realtime_corrector.RailForecaster.prepare`."""
        for fc in self._spans.values():
            fc.prepare(steps)

    def prepare_track(self, position: ArrayLike, speed: ArrayLike, horizon: int) -> None:
        """Each touched span's :meth:`~.realtime_corrector.RailForecaster.prepare_track` for the
        magnets at ``position`` (m, on the line) moving at ``speed`` (m/s) over ``horizon`` steps."""
        x, v = magnet_arrays(position, speed)
        for g, idx, local in self._groups(x, v, int(horizon)):
            self._span(g).prepare_track(local, v[idx], int(horizon))

    def forecast(self, position: ArrayLike, speed: ArrayLike, force: ArrayLike, horizon: int) -> RailForecast:
        """The forecast over ``horizon`` steps (H ≥ 1) for magnets at ``position`` (m on the line,
        centres at t_m = the stepper's time) moving at ``speed`` (m/s), the guideway applying
        ``force`` (N, F_m) at t_m: the sum of the spans' forecasts (module docstring).

        Raises:
            ValueError: horizon < 1; ``force`` not one value per magnet.
        """
        if not (isinstance(horizon, (int, np.integer)) and horizon >= 1):
            raise ValueError(f"horizon = {horizon!r}; allowed: an integer >= 1 (steps)")
        big = int(horizon)
        x, v = magnet_arrays(position, speed)
        f = np.array(force, dtype=float).ravel()
        if f.size != x.size:
            raise ValueError(f"force has {f.size} values for {x.size} magnets; expected one per magnet")
        n, dt = x.size, float(self._line.dt)
        rows = np.zeros((2, big + 1, n))                     # r, ṙ: rows h = 0..H
        blocks = np.zeros((big * (big + 1) // 2, 2, n, n))   # [S, S'] of the pairs (h, j)
        for g, idx, local in self._groups(x, v, big):
            part = self._span(g).forecast(local, v[idx], f[idx], big)
            rows[0][:, idx] += part.rail
            rows[1][:, idx] += part.rate
            if isinstance(idx, slice):
                blocks[:, :, idx, idx] += part.blocks
            else:
                blocks[:, :, idx[:, None], idx] += part.blocks
        xs = x[None, :] + v[None, :] * (np.arange(big + 1, dtype=float)[:, None] * dt)     # x_{m+h}
        if self._irregularity is not None:     # ū, v·dū/dx at x_{m+h}, as RailUnderMagnets adds them
            zero = np.zeros_like(xs)
            u, u_rate = with_irregularity(self._irregularity, xs, np.broadcast_to(v, xs.shape), zero, zero)
            rows[0] += u
            rows[1] += u_rate
        st = self._line.stepper
        return frozen_record(RailForecast, time=float(st.time), dt=dt, force=f, rail=rows[0], rate=rows[1],
                             blocks=blocks, position=xs)


def rail_forecaster(interface: Any, ahead: int = AHEAD_STEPS) -> RailForecaster | LineForecaster:
    """The forecaster of a guideway's rail under the magnets: :class:`LineForecaster` over a line
    of several jointed segments, else :class:`~.realtime_corrector.RailForecaster`.

    Raises:
        ValueError: the stepper is not exact (names ``integrator.method``).
    """
    line = getattr(interface, "structure", interface)
    if isinstance(line, LineInterface) and line.line.segments > 1:
        return LineForecaster(interface, ahead=ahead)
    if isinstance(line, LineInterface):     # one segment: its own InterfaceJacobian, with the irregularity
        segment = line.interface(0, 0)
        irregularity = getattr(interface, "irregularity", None)
        return RailForecaster(RailUnderMagnets(segment, irregularity) if irregularity is not None else segment,
                              ahead=ahead)
    return RailForecaster(interface, ahead=ahead)
