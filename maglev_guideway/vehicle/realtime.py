"""The vehicle's side of the realtime (wall-clock) coupling with transport delays: a lead of L
steps and the guideway's rail forecast. numpy + the standard library, no ROS.

In realtime mode the loads the vehicle sends reach the guideway d_v steps later and the rail it
reads left the guideway d_g steps ago (a step is dt, the guideway's grid t_k = k dt). The
vehicle therefore computes its loads L ≥ d_v steps ahead of the guideway: at wall-clock step k
its model is at t_{k+L}; it takes the newest rail forecast it holds, stamped t_m (m ≥ k − d_g;
:class:`~maglev_guideway.model.realtime_corrector.RailForecast`, published by the guideway every
step or every few), and the forces F_{m+1..k+L} it has itself sent for the steps after t_m (the
plan; a stamp it did not send is one at which the guideway holds the force before it), and has
the rail of its coming step exactly (the guideway is linear):

    r_{k+L}      = r̂_{m+h−1} + Σ_{j<h} S_{h−1,j} (F_{m+j} − F_m),       h = k + L + 1 − m
    r_{k+L+1}(F) = r̂_{m+h} + Σ_{j<h} S_{h,j} (F_{m+j} − F_m) + S_{h,h} (F − F_m)

(and the rates with S'). That affine end rail is a strong-coupling step's
:class:`~maglev_guideway.model.interface.RailPrediction` with the force held at F_{k+L} and the
sensitivity S_{h,h}; :meth:`~maglev_guideway.vehicle.model.VehicleModel.strong_step` solves
F_{k+L+1} against it (Newton, :mod:`.strong`), and the vehicle sends it stamped t_{k+L+1}. The
guideway steps t_{k+L} → t_{k+L+1} from F_{k+L} to it (first-order hold), so the loop is the
monolithic strong coupling of :mod:`maglev_guideway.studies.coupled` whatever the delays, as long
as d_v ≤ L and h ≤ H (the forecast's horizon); the ``stability`` analysis of the delayed map
(``--delay-steps``) shows it, and :mod:`maglev_guideway.studies.delayed` runs it. This is the
dead-time compensation of O. J. M. Smith (Chem. Eng. Prog. 53 (1957) 217–219) with the exact
model of the plant, which the guideway itself supplies as its Markov parameters S_{h,j}.

Beyond the design (a load later than L steps: the guideway holds the newest it has; a forecast
older than H − L − 1 steps: the forecast is extrapolated, :meth:`RailForecast.blocks`) the step is
no longer exact; both are counted (:attr:`RealtimePredictor.late_forecasts`).

The guideway may publish its forecast only every few steps (``realtime.forecast_every``, with a
horizon longer by as many steps): the vehicle reads the newest one's later rows, h grows until the
next arrives. When the vehicle advances several steps at once (its own step was late, or a newer
forecast lifted the horizon's cap on its lead, :meth:`RealtimePredictor.target`), every step whose
loads are stamped after ``send_after`` (the caller's estimate of the guideway's step plus L − 1:
loads still L steps ahead) is solved strongly and its loads are sent, so that the guideway still
applies them in time.

Catching up (at start, when the first forecast arrives, or after the vehicle fell behind the
guideway): the other steps before the target are integrated against the forecast rail with the
sensitivity set to 0 and their forces are not sent: the guideway holds the force it has, as the
plan assumes.

SI units; rail deflections, rates and forces positive DOWNWARD.
"""
from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

if TYPE_CHECKING:
    from ..model.interface import RailPrediction
    from ..model.realtime_corrector import RailForecast
    from .model import MagnetLoads, VehicleModel

__all__ = ["RealtimePredictor"]

FloatArray = NDArray[np.float64]


class RealtimePredictor:
    """The vehicle's lead, its plan of the forces it sent, and the inputs of its next step.

    Steps are indices on the guideway's grid (t_k = k dt, k = 0 at the guideway's start); the
    caller maps stamps to them.

    Args:
        count: magnets n.
        dt: s, the step.
        lead: L, steps the vehicle's loads are computed ahead of the guideway (≥ the loads'
            transport delay in steps).
        keep: steps of plan kept behind the newest forecast.

    Raises:
        ValueError: lead < 0 or dt ≤ 0.
    """

    def __init__(self, count: int, dt: float, lead: int, keep: int = 64) -> None:
        if not (isinstance(lead, (int, np.integer)) and lead >= 0):
            raise ValueError(f"lead = {lead!r} steps; allowed: an integer >= 0")
        if not dt > 0.0:
            raise ValueError(f"dt = {dt!r} s; allowed: > 0 s")
        self.count = int(count)
        self.dt = float(dt)
        self.lead = int(lead)
        self.keep = int(keep)
        self._plan: dict[int, FloatArray] = {}
        self.late_forecasts = 0     #: steps whose forecast was beyond its horizon (extrapolated)
        self.catch_up_steps = 0     #: steps integrated without sending their loads (the guideway holds)
        self.short_leads = 0        #: targets the forecast's horizon cut short (:meth:`target`)

    # ------------------------------------------------------------------ the plan
    def record(self, step: int, force: ArrayLike) -> None:
        """The vehicle has sent the loads stamped t_step (N per magnet)."""
        self._plan[int(step)] = np.asarray(force, dtype=float).copy()

    def steps(self) -> list[int]:
        """The stamps (steps) of the plan kept, in order."""
        return sorted(self._plan)

    def force(self, step: int) -> FloatArray:
        """N, a copy of the loads sent stamped t_step (KeyError: not in the plan)."""
        return self._plan[int(step)].copy()

    def planned(self, start: int, stop: int, base: ArrayLike) -> FloatArray:
        """N, (stop − start, n): the forces the guideway applies at t_{start+1..stop} as the
        vehicle expects them: its own loads, and where it sent none, the force before (starting
        from ``base``, the force at t_start)."""
        out = np.empty((max(stop - start, 0), self.count))
        f = np.asarray(base, dtype=float)
        for i, k in enumerate(range(start + 1, stop + 1)):
            f = self._plan.get(k, f)
            out[i] = f
        return out

    def forget_before(self, step: int) -> None:
        """Drop the plan before t_{step − keep} (the forecasts no longer reach back so far)."""
        for k in [k for k in self._plan if k < step - self.keep]:
            del self._plan[k]

    # ------------------------------------------------------------------ one step
    def inputs(self, forecast: "RailForecast", forecast_step: int, step: int
               ) -> tuple[FloatArray, FloatArray, "RailPrediction"]:
        """(r m, ṙ m/s at t_step, the RailPrediction of t_{step+1}) for the vehicle's step
        t_step → t_{step+1} from ``forecast`` stamped t_m (m = ``forecast_step`` ≤ step) and the
        plan (module docstring). Counts a forecast used beyond its horizon.

        Raises:
            ValueError: the forecast is newer than the step (m > step).
        """
        m = int(forecast_step)
        if m > step:
            raise ValueError(f"forecast of step {m} is newer than the vehicle's step {step}: it cannot "
                             "give the rail of an earlier step")
        h = step + 1 - m
        if h > forecast.horizon:
            self.late_forecasts += 1
        forces = self.planned(m, step, forecast.force)
        return forecast.step_prediction(h, forces)

    def target(self, now_step: int, forecast_step: int, horizon: int) -> int:
        """The step to advance to at the guideway's step ``now_step`` (on the shared clock) with
        the newest forecast stamped t_m (m = ``forecast_step``, H = ``horizon``): L steps ahead,
        max(now, m) + L + 1, but never beyond what the forecast covers, m + H (a guideway behind
        its schedule, or a forecast late, then paces the vehicle; counted in :attr:`short_leads`)."""
        wanted = max(int(now_step), int(forecast_step)) + self.lead + 1
        if wanted > forecast_step + horizon:
            self.short_leads += 1
            return int(forecast_step) + int(horizon)
        return wanted

    def advance(self, model: "VehicleModel", forecast: "RailForecast", forecast_step: int,
                target: int, send_after: int | None = None) -> "list[tuple[int, MagnetLoads]]":
        """Advance ``model`` (EMS, its time = its step × dt) to t_target with the forecast, and
        return the loads to send, (step, loads) in order, each recorded in the plan: those of
        t_target, and of every earlier step after t_``send_after`` (the newest step the guideway
        is known to have reached: loads stamped later can still be applied; default: only
        t_target's). The other steps are catch-up steps (module docstring), and a model behind the
        forecast (step < m) steps against the forecast's rail now, held explicitly. Empty when the
        model is already at t_target.
        """
        step = int(round(model.time / self.dt))
        last = target - 1 if send_after is None else int(send_after)
        sent: list[tuple[int, MagnetLoads]] = []
        while step < target:
            if step < forecast_step:
                model.advance(self.dt, forecast.rail[0], forecast.rate[0])
            else:
                r0, v0, prediction = self.inputs(forecast, forecast_step, step)
                if step + 1 < target and step + 1 <= last:   # catch-up: the guideway will not apply this force
                    self.catch_up_steps += 1
                    zero = np.zeros_like(prediction.sensitivity)
                    prediction = dataclasses.replace(prediction, sensitivity=zero, rate_sensitivity=zero)
                    model.strong_step(self.dt, r0, v0, prediction)
                else:
                    loads = model.strong_step(self.dt, r0, v0, prediction)
                    self.record(step + 1, loads.force)
                    sent.append((step + 1, loads))
            step += 1
        self.forget_before(int(forecast_step))
        return sent
