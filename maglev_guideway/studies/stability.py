"""Linear stability of the levitation loop over the elastic guideway, and of the lockstep maps
that couple the two in co-simulation. numpy/scipy only, no ROS.

The car stands (speed 0) with its reference (front) at X on the span. The coupled system is

    M q̈ + C q̇ + K q = B U F,      ẏ = f(y, r, ṙ),      F = F_rail(y, r, ṙ)
    r = R q,  ṙ = R q̇                 (footprint means under the standing magnets)

(guideway of Wang et al., J. Sound Vib. 305 (2007) 621–640 in its generalised coordinates q,
load features U of the magnet footprints, vehicle y of :class:`~maglev_guideway.vehicle.ems.EmsDynamics`).

* Equilibrium: every gap at its nominal value c0 (the integral action), the magnets on the
  statically deflected rail. With F_j = m g + S_j, S_j = P + k_s(z_b + θ a_j − z_j), z_j = r_j,
  ΣS_j = M_b g and ΣS_j a_j = 0, it is one linear system in (q, z_b, θ) (:func:`equilibrium`);
  currents, integrator states follow from the force law.
* Continuous-time linearisation ż = A z about it (central differences of the coupled
  right-hand side, steps ≈ 1e-6 of each state's working amplitude): eigenvalues λ; the loop is
  physically stable when max Re λ < 0.
* Lockstep maps: one co-simulation step z_{k+1} = T z_k, linearised by central differences of
  the step functions that ship: ``strong`` (guideway prediction, the vehicle's Newton solve of
  its end force, guideway FOH step: :mod:`maglev_guideway.model.interface`,
  :mod:`maglev_guideway.vehicle.strong`) and ``explicit`` (loads of t_k held over the step, the
  vehicle against r_k + ṙ_k τ). Spectral radius ρ(T); growth rate ln ρ / dt (1/s), to compare
  with max Re λ. On zero-order / first-order hold and the stability of Jacobi-type exchanges see
  Busch, "Continuous approximation techniques for co-simulation methods: analysis of numerical
  stability and local error", ZAMM 96 (2016) 1061–1081.
* Realtime: one period of the wall-clock loop with transport delays of d_v steps (loads) and
  d_g steps (rail), z_{k+1} = T z_k over the whole state of :class:`~.delayed.DelayedLoop` —
  guideway, vehicle, every message in flight, the loads waiting at the guideway and the
  vehicle's plan of the forces it sent — linearised by central differences of the loop's period
  (:func:`realtime_map`), for a scheme of :data:`~.delayed.SCHEMES`: ``explicit`` (today's
  realtime nodes), ``predictive`` (the vehicle L steps ahead, solving each step against the
  guideway's H-step rail forecast: :mod:`maglev_guideway.vehicle.realtime`) or ``law`` (with the
  guideway applying the vehicle's force law within its step). The map has the same
  growth rate ln ρ / dt as the strong lockstep map whenever d_v ≤ L and d_g + L + 1 ≤ H: the
  forecast makes the delayed loop the monolithic one. A fractional offset of the two nodes'
  schedules only decides which integer delays a message gets (the predictive vehicle computes
  on the guideway's grid t_k, whatever its own tick), so integer d_v, d_g cover it.

The mode that the least damped eigenvalue belongs to is attributed to the subsystem with the
largest share of its energy: bridge or rail (q̇ᵀM q̇ + qᵀK q over each deck's coordinates) or
vehicle (twice the kinetic energy of magnets and body, plus the secondary springs).
"""
from __future__ import annotations

import copy
import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..model.parameters import ConfigError, GuidewayParameters
from ..model.structure import FloatArray
from ..vehicle.model import VehicleModel
from ..vehicle.params import VehicleParams
from ..vehicle.strong import rail_end_sensitivities, solve_strong_step
from .coupled import CoupledRun
from .delayed import SCHEMES as REALTIME_SCHEMES
from .delayed import DelayedLoop, Delays, scheme_defaults

__all__ = ["CoupledLinearisation", "analyse", "equilibrium", "linearise", "lockstep_map", "realtime_map"]

#: Largest transport delay (steps, either direction) of the realtime analysis: the map's state grows
#: with the delays and the forecast's horizon (≈ 1 200 states at 3 steps each way).
MAX_ANALYSIS_DELAY = 5

#: Tolerance of the strong step's Newton solve inside the finite differences of the map: the
#: force must be converged far below the differences' own size (steps ≈ 1e-6 of the amplitudes).
_MAP_TOLERANCE = 1.0e-13


@dataclass
class CoupledLinearisation:
    """The coupled system about its equilibrium with the car standing at one position."""

    run: CoupledRun              #: the run whose functions are linearised (speed 0)
    position: float              #: m, vehicle reference (front)
    w_eq: FloatArray             #: guideway state [q; q̇] at equilibrium
    y_eq: FloatArray             #: vehicle state at equilibrium (full layout)
    active: np.ndarray           #: indices of the vehicle's dynamic states
    A: FloatArray                #: continuous-time Jacobian of z = [q; q̇; y_active]
    scales: FloatArray           #: finite-difference steps per state of z

    @property
    def size(self) -> int:
        """Dimension of z."""
        return int(self.A.shape[0])

    def z_eq(self) -> FloatArray:
        """z at equilibrium."""
        return np.concatenate([self.w_eq, self.y_eq[self.active]])


def _standing(vparams: VehicleParams, position: float) -> VehicleParams:
    return dataclasses.replace(vparams, speed=0.0, start_position=float(position),
                               end_position=max(float(position) + 1.0, vparams.end_position))


def default_position(params: GuidewayParameters, vparams: VehicleParams) -> float:
    """m, the reference (front) that centres the magnets on the span."""
    return 0.5 * params.span_length + float(np.mean(vparams.magnets.offsets))


def equilibrium(run: CoupledRun) -> tuple[FloatArray, FloatArray]:
    """(w_eq, y_eq): the static equilibrium of the standing car on the guideway (module docstring)."""
    veh = run.vehicle
    dyn = veh.dynamics
    if dyn is None:
        raise ValueError(f"controller = {veh.params.controller!r}: the stability analysis needs a "
                         "controller with closed-loop dynamics; allowed: ems")
    g = run.guideway
    n, nq = veh.count, g.M.shape[0]
    x = veh.magnet_positions(0.0)
    R, _ = run.interface.readout_rows(x, np.zeros(n))
    Rq = R[:, :nq]                                   # r = Rq q
    bu = g.load_input @ run.interface.unit_features(x)   # generalised force per magnet force (nq × n)
    a = np.asarray(dyn.arm, dtype=float)
    ks, f0 = dyn.ks, dyn.m * dyn.g + dyn.P
    pitch = bool(dyn.pitch)
    # unknowns [q, z_b, θ]: K q − BU (f0 + ks (z_b + θ a − Rq q)) = 0; Σ(z_b + θ a − Rq q) = 0; Σ a(...) = 0
    m = nq + 2
    lhs = np.zeros((m, m))
    rhs = np.zeros(m)
    lhs[:nq, :nq] = g.K + ks * bu @ Rq
    lhs[:nq, nq] = -ks * bu.sum(axis=1)
    lhs[:nq, nq + 1] = -ks * bu @ a
    rhs[:nq] = bu @ np.full(n, f0)
    lhs[nq, :nq] = -Rq.sum(axis=0)
    lhs[nq, nq] = n
    lhs[nq, nq + 1] = a.sum()
    if pitch:
        lhs[nq + 1, :nq] = -(a @ Rq)
        lhs[nq + 1, nq] = a.sum()
        lhs[nq + 1, nq + 1] = a @ a
    else:
        lhs[nq + 1, nq + 1] = 1.0
    sol = np.linalg.solve(lhs, rhs)
    q, zb, th = sol[:nq], sol[nq], sol[nq + 1]
    r = Rq @ q
    s = dyn.P + ks * (zb + th * a - r)
    f = dyn.m * dyn.g + s
    y = np.zeros(dyn.size)
    y[dyn.sl_z] = r
    y[dyn.sl_i] = dyn.c0 * np.sqrt(f / dyn.Ktot)
    if dyn.ki > 0.0:
        y[dyn.sl_eta] = (f - dyn.F_ff) / dyn.ki
    y[dyn.ix_zb] = zb
    y[dyn.ix_th] = th
    return np.concatenate([q, np.zeros(nq)]), y


def _scales(run: CoupledRun, w_eq: FloatArray, y_eq: FloatArray, active: np.ndarray) -> FloatArray:
    """Finite-difference steps: 1e-6 of a working amplitude of each kind of state."""
    dyn = run.vehicle.dynamics
    assert dyn is not None
    nq = run.guideway.M.shape[0]
    qs = max(float(np.max(np.abs(w_eq[:nq]))), 1e-6)
    w_steps = np.concatenate([np.full(nq, 1e-6 * qs), np.full(nq, 1e-6 * qs * 100.0)])
    ys = np.empty(dyn.size)
    ys[dyn.sl_z] = 1e-9
    ys[dyn.sl_v] = 1e-7
    ys[dyn.sl_i] = 1e-6
    ys[dyn.sl_eta] = 1e-10
    ys[[dyn.ix_zb, dyn.ix_vb, dyn.ix_th, dyn.ix_w]] = (1e-9, 1e-7, 1e-10, 1e-8)
    return np.concatenate([w_steps, ys[active]])


def linearise(params: GuidewayParameters, vparams: VehicleParams, position: float | None = None,
              stiffness_scale: float = 1.0) -> CoupledLinearisation:
    """The coupled linearisation with the car standing at ``position`` (m, front; default: centred).

    ``stiffness_scale`` multiplies the guideway's K (1: the model; large: the rigid-guideway limit).
    """
    if position is None:
        position = default_position(params, vparams)
    vehicle = VehicleModel(_standing(vparams, position))
    run = CoupledRun(params, vehicle, "strong")
    if stiffness_scale != 1.0:
        run.guideway = copy.copy(run.guideway)              # this run's copy (CoupledRun's model is shared)
        run.guideway.K = run.guideway.K * stiffness_scale
    dyn = vehicle.dynamics
    if dyn is None:
        raise ValueError(f"controller = {vparams.controller!r}: the stability analysis needs a controller "
                         "with closed-loop dynamics; allowed: ems")
    w_eq, y_eq = equilibrium(run)
    active = dyn.active_states()
    g = run.guideway
    nq = g.M.shape[0]
    n = vehicle.count
    x = vehicle.magnet_positions(0.0)
    R, Rrate = run.interface.readout_rows(x, np.zeros(n))
    bu = g.load_input @ run.interface.unit_features(x)
    minv = np.linalg.inv(g.M)

    def rhs(z: FloatArray) -> FloatArray:
        w = z[: 2 * nq]
        y = y_eq.copy()
        y[active] = z[2 * nq:]
        r, rdot = R @ w, Rrate @ w
        f = np.asarray(dyn.rail_force_list(y.tolist(), r.tolist(), rdot.tolist()))
        qdd = minv @ (bu @ f - g.C @ w[nq:] - g.K @ w[:nq])
        return np.concatenate([w[nq:], qdd, dyn.rhs(y, r, rdot)[active]])

    z0 = np.concatenate([w_eq, y_eq[active]])
    scales = _scales(run, w_eq, y_eq, active)
    A = np.empty((z0.size, z0.size))
    for k in range(z0.size):
        zp, zm = z0.copy(), z0.copy()
        zp[k] += scales[k]
        zm[k] -= scales[k]
        A[:, k] = (rhs(zp) - rhs(zm)) / (2.0 * scales[k])
    return CoupledLinearisation(run, float(position), w_eq, y_eq, active, A, scales)


def lockstep_map(lin: CoupledLinearisation, scheme: str, single_update: bool = False) -> FloatArray:
    """T of one co-simulation step (``strong`` or ``explicit``) about the equilibrium, by central
    differences of the shipped step functions (the guideway's interface functions and the
    vehicle's strong solve / RK4 step). ``single_update``: the strong step with one integration
    (one Newton update from F_k, the state corrected linearly) instead of the converged one."""
    run = lin.run
    veh = run.vehicle
    dyn = veh.dynamics
    assert dyn is not None
    nq = run.guideway.M.shape[0]
    n = veh.count
    dt = run.dt
    sub = veh.params.ems.integrator.substeps
    x = veh.magnet_positions(0.0)
    v = np.zeros(n)
    ij = run.interface
    stepper = ij.stepper
    w_eq, y_eq, active = lin.w_eq, lin.y_eq, lin.active
    r_eq, rd_eq = [a for a in ij.readout_rows(x, v)][0] @ w_eq, ij.readout_rows(x, v)[1] @ w_eq
    f_eq = np.asarray(dyn.rail_force_list(y_eq.tolist(), r_eq.tolist(), rd_eq.tolist()))
    stepper.q[:], stepper.qdot[:] = w_eq[:nq], w_eq[nq:]
    pred_eq = ij.predict(x, v, f_eq)
    sens = rail_end_sensitivities(dyn, y_eq.tolist(), dt, r_eq.tolist(), rd_eq.tolist(),
                                  *pred_eq.rail(f_eq), sub)

    def step(z: FloatArray) -> FloatArray:
        stepper.q[:], stepper.qdot[:] = z[:nq], z[nq: 2 * nq]
        y = y_eq.copy()
        y[active] = z[2 * nq:]
        yl = y.tolist()
        r, rdot = ij.rail(x, v)
        rl, rdl = r.tolist(), rdot.tolist()
        f_k = np.asarray(dyn.rail_force_list(yl, rl, rdl))
        if scheme == "strong":
            pred = ij.predict(x, v, f_k)
            res = solve_strong_step(dyn, yl, dt, rl, rdl, pred, sub, guess=f_k, rail_sensitivities=sens,
                                    tolerance=_MAP_TOLERANCE, max_iterations=30, single_update=single_update)
            ij.step_strong(x, v, f_k, res.force)
            y1 = res.state
        else:
            y1 = dyn.integrate(yl, dt, rl, rdl, sub)[0]
            ij.step_strong(x, v, f_k, f_k)
        out = np.concatenate([stepper.q, stepper.qdot, np.asarray(y1)[active]])
        return out

    z0 = lin.z_eq()
    T = np.empty((z0.size, z0.size))
    for k in range(z0.size):
        zp, zm = z0.copy(), z0.copy()
        zp[k] += lin.scales[k]
        zm[k] -= lin.scales[k]
        T[:, k] = (step(zp) - step(zm)) / (2.0 * lin.scales[k])
    stepper.q[:], stepper.qdot[:] = w_eq[:nq], w_eq[nq:]
    return T


def realtime_map(lin: CoupledLinearisation, scheme: str, delays: Delays, lead: int | None = None,
                 horizon: int | None = None) -> FloatArray:
    """T of one period of the realtime loop with fixed transport delays (d_v loads, d_g rail;
    :class:`~maglev_guideway.studies.delayed.DelayedLoop`, ``scheme`` one of its
    :data:`~maglev_guideway.studies.delayed.SCHEMES`) about the equilibrium, by central
    differences of the loop's period over its whole state: guideway, vehicle, the messages in
    flight, the loads at the guideway and the vehicle's plan (module docstring, "Realtime")."""
    run = lin.run
    dyn = run.vehicle.dynamics
    assert dyn is not None
    nq = run.guideway.M.shape[0]
    x = run.vehicle.magnet_positions(0.0)
    v = np.zeros(run.vehicle.count)
    ij = run.interface
    stepper = ij.stepper
    stepper.q[:], stepper.qdot[:] = lin.w_eq[:nq], lin.w_eq[nq:]
    r_eq, rd_eq = ij.rail(x, v)
    f_eq = np.asarray(dyn.rail_force_list(lin.y_eq.tolist(), r_eq.tolist(), rd_eq.tolist()))
    pred_eq = ij.predict(x, v, f_eq)
    sens = rail_end_sensitivities(dyn, lin.y_eq.tolist(), run.dt, r_eq.tolist(), rd_eq.tolist(),
                                  *pred_eq.rail(f_eq), run.vehicle.params.ems.integrator.substeps)
    loop = DelayedLoop(run, scheme, delays, lead=lead, horizon=horizon, tolerance=_MAP_TOLERANCE,
                       sensitivities=sens)
    loop.start_from(lin.w_eq, lin.y_eq)
    z0 = loop.state_vector()
    floor = {"force": 1e-6 * dyn.F_static, "rail": 1e-9, "rate": 1e-7}
    base = lin.scales
    scales = np.array([floor[k] for k in loop.state_kinds()[base.size:]])
    scales = np.concatenate([base, scales])

    def period(z: FloatArray) -> FloatArray:
        loop.start_from(lin.w_eq, lin.y_eq)
        loop.set_state_vector(z)
        loop.step()
        out = loop.state_vector()
        if out.size != z.size:
            raise AssertionError(f"the delayed loop's state changed size: {z.size} -> {out.size}")
        return out

    T = np.empty((z0.size, z0.size))
    for k in range(z0.size):
        zp, zm = z0.copy(), z0.copy()
        zp[k] += scales[k]
        zm[k] -= scales[k]
        T[:, k] = (period(zp) - period(zm)) / (2.0 * scales[k])
    stepper.q[:], stepper.qdot[:] = lin.w_eq[:nq], lin.w_eq[nq:]
    return T


def mode_shares(lin: CoupledLinearisation, vector: np.ndarray) -> dict[str, float]:
    """Energy shares (sum 1) of bridge, rail and vehicle in one eigenvector of A."""
    run = lin.run
    g = run.guideway
    nq = g.M.shape[0]
    dyn = run.vehicle.dynamics
    assert dyn is not None
    q, qd = vector[:nq], vector[nq: 2 * nq]
    y = np.zeros(dyn.size, dtype=complex)
    y[lin.active] = vector[2 * nq:]
    shares: dict[str, float] = {}
    for deck in ("bridge", "rail"):
        try:
            sl = g.dofs(deck) if hasattr(g, "dofs") else None
        except KeyError:
            sl = None
        if sl is None:
            idx = np.array([i for i, lab in enumerate(g.dof_labels) if deck in lab.lower()], dtype=int)
        else:
            idx = np.arange(nq)[sl]
        mb, kb = g.M[np.ix_(idx, idx)], g.K[np.ix_(idx, idx)]
        shares[deck] = float(np.real(np.conj(qd[idx]) @ mb @ qd[idx] + np.conj(q[idx]) @ kb @ q[idx]))
    a = np.asarray(dyn.arm)
    zdot, zb, th = y[dyn.sl_v], y[dyn.ix_zb], y[dyn.ix_th]
    stretch = zb + th * a - y[dyn.sl_z]
    shares["vehicle"] = float(dyn.m * np.sum(np.abs(zdot) ** 2) + dyn.Mb * abs(y[dyn.ix_vb]) ** 2
                              + dyn.Ib * abs(y[dyn.ix_w]) ** 2 + dyn.ks * np.sum(np.abs(stretch) ** 2))
    total = sum(shares.values()) or 1.0
    return {k: v / total for k, v in shares.items()}


def _map_summary(T: FloatArray, dt: float) -> dict[str, Any]:
    rho = float(np.max(np.abs(np.linalg.eigvals(T))))
    return {"dt": dt, "spectral_radius": rho, "growth_rate_per_s": math.log(rho) / dt, "stable": bool(rho < 1.0)}


def check_delay_steps(value: Any, key: str = "delay_steps") -> tuple[int, int]:
    """(d_v, d_g) from N (both directions) or (N_loads, N_rail); ConfigError naming ``key`` unless
    integers 0..:data:`MAX_ANALYSIS_DELAY`."""
    items = value if isinstance(value, (tuple, list)) else (value, value)
    ok = len(items) == 2 and all(isinstance(d, (int, np.integer)) and not isinstance(d, bool)
                                 and 0 <= d <= MAX_ANALYSIS_DELAY for d in items)
    if not ok:
        raise ConfigError(f"{key}: invalid value {value!r}; allowed: N or (N_LOADS, N_RAIL), integers "
                          f"0..{MAX_ANALYSIS_DELAY} (steps)")
    return int(items[0]), int(items[1])


def realtime_summary(lin: CoupledLinearisation, scheme: str, delay_steps: tuple[int, int],
                     lead: int | None = None, horizon: int | None = None) -> dict[str, Any]:
    """The ``realtime`` entry of :func:`analyse`: dt, delay_steps {loads, rail}, scheme, lead,
    horizon, states, spectral_radius, growth_rate_per_s, stable."""
    delays = Delays.fixed(*delay_steps)
    big_l, big_h = scheme_defaults(scheme, delays, lead, horizon)
    T = realtime_map(lin, scheme, delays, lead=big_l, horizon=big_h)
    return {"scheme": scheme, "delay_steps": {"loads": delay_steps[0], "rail": delay_steps[1]},
            "lead": big_l, "horizon": big_h, "states": int(T.shape[0]), **_map_summary(T, lin.run.dt)}


def analyse(params: GuidewayParameters, vparams: VehicleParams, position: float | None = None,
            dt: float | None = None, stiffness_scale: float = 1.0, delay_steps: Any = None,
            realtime_scheme: str = "predictive", lead: int | None = None,
            horizon: int | None = None) -> dict[str, Any]:
    """The ``stability`` JSON: eigenvalues of the coupled loop, the least damped mode, and with
    ``dt`` the lockstep maps (``lockstep``: strong, converged; ``explicit_lockstep``: explicit;
    ``single_update_lockstep``: strong with one integration per step). With ``delay_steps``
    (N, or (N_loads, N_rail)) also ``realtime``: the delayed realtime map of ``realtime_scheme``
    (:func:`realtime_summary`; ``lead``, ``horizon``: the scheme's, default exact for the
    delays) at ``dt`` or the guideway's integrator.dt."""
    if dt is not None:
        if not (math.isfinite(dt) and dt > 0.0):
            raise ConfigError(f"--dt: invalid value {dt!r} s; allowed: > 0 s")
        params = dataclasses.replace(params, dt=float(dt))
    if delay_steps is not None:
        delay_steps = check_delay_steps(delay_steps)
        if realtime_scheme not in REALTIME_SCHEMES:
            raise ConfigError(f"realtime_scheme: invalid value {realtime_scheme!r}; allowed: "
                              f"{', '.join(REALTIME_SCHEMES)}")
        for key, val, lo in (("lead", lead, 0), ("horizon", horizon, 1)):
            if val is not None and not (isinstance(val, (int, np.integer)) and lo <= val <= 2 * MAX_ANALYSIS_DELAY + 1):
                raise ConfigError(f"{key}: invalid value {val!r}; allowed: integers {lo}..{2 * MAX_ANALYSIS_DELAY + 1}")
    lin = linearise(params, vparams, position, stiffness_scale)
    lam, vec = np.linalg.eig(lin.A)
    order = np.argsort(-lam.real)
    lam, vec = lam[order], vec[:, order]
    k = next((i for i in range(lam.size) if lam[i].imag >= 0.0), 0)
    worst = lam[k]
    shares = mode_shares(lin, vec[:, k])
    out: dict[str, Any] = {
        "position_m": lin.position,
        "eigenvalues": [[float(z.real), float(z.imag)] for z in lam],
        "max_real_part": float(lam.real.max()),
        "stable": bool(lam.real.max() < 0.0),
        "least_damped": {"eigenvalue": [float(worst.real), float(worst.imag)],
                         "frequency_hz": float(abs(worst.imag) / (2.0 * math.pi)),
                         "damping_ratio": float(-worst.real / abs(worst)) if abs(worst) > 0 else 0.0,
                         "subsystem": max(shares, key=lambda s: shares[s]), "energy_shares": shares},
    }
    if dt is not None:
        out["lockstep"] = _map_summary(lockstep_map(lin, "strong"), lin.run.dt)
        out["explicit_lockstep"] = _map_summary(lockstep_map(lin, "explicit"), lin.run.dt)
        out["single_update_lockstep"] = _map_summary(lockstep_map(lin, "strong", single_update=True), lin.run.dt)
    if delay_steps is not None:
        out["realtime"] = realtime_summary(lin, realtime_scheme, delay_steps, lead, horizon)
    return out
