"""Equations of motion of the EMS vehicle: levitation magnets, current loops, gap controllers,
secondary suspension and a rigid car body (bounce + pitch). numpy + the standard library, no ROS.

Sign convention: every vertical displacement is positive DOWNWARD, as the guideway's deflection.
Per magnet j (merged left + right electromagnets of one levitation point):

    gap              c_j   = c0 + z_j − r_j                       (m)
    magnet force     F_j   = min(n_c·K·(i_j / c_j)², F_sat),   K = μ0 N² A / 4
                     (N, attracts magnet up, rail down; F_sat = n_c A B_sat²/μ0, iron saturation)
    coil             L(c) di/dt = u − R i + (2K i / c²) dc/dt,   L(c) = 2K / c
    secondary        S_j   = P + k_s (z_b + θ a_j − z_j) + c_s (ż_b + θ̇ a_j − ż_j)
    magnet           m z̈_j = m g + S_j − F_j + C_j − D_j
    body bounce      M_b z̈_b = M_b g − Σ S_j
    body pitch       I_b θ̈  = − Σ S_j a_j                          (θ > 0: nose down)

with C_j, D_j ≥ 0 the penalty contact forces of the pole face on the rail (gap < 0) and of the
landing skids on the track (gap > landing_gap): C = max(k(−c) + d(−ċ), 0) while c < 0, D = max(k(c −
c_land) + d ċ, 0) while c > c_land. The force on the rail (downward) is F_j − C_j + D_j.
r_j is the rail deflection under the magnet, z_j, z_b the magnet and body displacements from
their nominal positions, a_j the position of magnet j ahead of the body's centre of mass (which is
at the mean magnet position, so the static preload P = M_b g / n is the same for every magnet).
The force law and the inductance are those of a U-core electromagnet with two pole faces of area
A in series and the iron reluctance neglected (Sinha 1987; the standard single-magnet EMS model,
see the review of Zhou et al. 2010); L(c) = 2K/c follows from the flux linkage λ = μ0 N² A i / (2c).

Gap controller (per magnet), e = c − c0, η = ∫ e dt:

    F_d   = s_ff F_st + k_p e + k_d ċ + k_i η          (F_st = m g + P, the static force)
    i_ref = c · sqrt(max(F_d, 0) / (n_c K)),  clipped to [0, i_max]

i.e. a PID on the gap plus static force feed-forward, whose force demand is turned into a current
demand by inverting the force law at the measured gap (linearising control; Trumper et al. 1997,
IEEE Trans. Control Syst. Technol. 5(4)). Integral anti-windup: |k_i η| ≤ 1.5 F_st (enough
for any feed-forward error allowed by ``feedforward_scale`` ∈ [0, 2]).

Current loop: ``coil`` integrates the coil ODE above with the voltage

    u = R i + L(c) ω_c (i_ref − i) − (2K i / c²) ċ,   clipped to ±u_max,

so that di/dt = ω_c (i_ref − i) exactly while the chopper is not saturated; ``first_order`` uses
di/dt = ω_c (i_ref − i) directly (no saturation; the voltage it would need is still reported).
The chopper cannot reverse the current (freewheel diode): i ≥ 0.

The gap used in the force law and the inductance is floored at ``GAP_FLOOR`` to keep them finite
after contact; past contact the results are only indicative (the status reports the contact).

Implementation note: the right-hand side is a plain Python loop over the magnets. With n ≈ 10
every numpy call costs ~1–2 µs of overhead, so the vectorised form needed ≈ 75 µs per evaluation
against ≈ 15 µs for the loop (measured on the development machine). The integrations
(:meth:`EmsDynamics.integrate`, :meth:`EmsDynamics.integrate_ramp`) and the rail force
(:meth:`EmsDynamics.rail_force_list`) and the outputs (:meth:`EmsDynamics.outputs`) run compiled
where the optional C extension is built
(:mod:`.ems_kernels`, ``_ems_kernels.c``: the same floating-point operations in the same order, so
the same doubles, ≈ 35× faster per call); the Python loops here are its twin and the reference
(``use_compiled=False``, or ``MAGLEV_GUIDEWAY_KERNELS=numpy``). numpy is used for the public
arrays and the linear analysis.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from types import ModuleType

import numpy as np
from numpy.typing import NDArray

from ..recent import RecentResults
from ..records import frozen_record
from . import ems_kernels
from .params import VehicleParams

__all__ = ["EmsDynamics", "EmsOutputs", "GAP_FLOOR"]

FloatArray = NDArray[np.float64]

#: m, smallest gap used in F = K(i/c)² and L = 2K/c (only reached after contact).
GAP_FLOOR: float = 1.0e-4

#: The fields of :class:`EmsOutputs` in the order of the extension's ``outputs`` rows (OUT_* of
#: ``_ems_kernels.c``).
_OUTPUT_FIELDS: tuple[str, ...] = ("gap", "gap_rate", "current", "current_reference", "current_limited", "voltage",
                                   "voltage_saturated", "magnet_force", "rail_force", "secondary_force")


@dataclass(frozen=True)
class EmsOutputs:
    """Algebraic outputs of the EMS model at one instant (arrays have one entry per magnet)."""

    gap: FloatArray  #: m, c
    gap_rate: FloatArray  #: m/s, dc/dt
    current: FloatArray  #: A, i (per coil)
    current_reference: FloatArray  #: A, i_ref (per coil), after clipping
    current_limited: NDArray[np.bool_]  #: i_ref clipped at i_max, or force demand ≤ 0
    voltage: FloatArray  #: V, u applied to each coil (coil model), or needed (first_order)
    voltage_saturated: NDArray[np.bool_]  #: |u_cmd| ≥ u_max
    magnet_force: FloatArray  #: N, electromagnetic force F (downward on the rail, upward on the magnet)
    rail_force: FloatArray  #: N, total force on the rail, downward: F − C + D (contact included)
    secondary_force: FloatArray  #: N, S (compressive, incl. static preload)


class EmsDynamics:
    """State-space form y' = f(y, r, ṙ) of the EMS vehicle, RK4 integration and linearisation.

    State layout (n magnets): ``[z (n), ż (n), i (n), η (n), z_b, ż_b, θ, θ̇]``; SI units
    (m, m/s, A, m·s, m, m/s, rad, rad/s). Internally the state is a Python list of floats.
    """

    def __init__(self, params: VehicleParams) -> None:
        e = params.ems
        n = params.magnets.count
        self.n: int = n
        self.g: float = e.gravity
        self.c0: float = e.nominal_gap
        self.m: float = e.magnet.mass
        self.K: float = e.magnet.force_constant
        self.Ktot: float = e.magnet.total_force_constant
        self.R: float = e.magnet.resistance
        self.u_max: float = e.magnet.max_voltage
        self.i_max: float = e.magnet.max_current
        self.F_sat: float = e.magnet.saturation_force
        self.Mb: float = e.car_body.mass
        self.Ib: float = e.car_body.pitch_inertia
        self.pitch: bool = e.car_body.pitch
        self.ks: float = e.secondary.stiffness
        self.cs: float = e.secondary.damping
        self.k_contact: float = e.contact.stiffness
        self.d_contact: float = e.contact.damping
        self.c_land: float = e.contact.landing_gap
        offsets = np.asarray(params.magnets.offsets, dtype=float)
        #: m, position of each magnet ahead of the body's centre of mass.
        self.arm: FloatArray = offsets.mean() - offsets
        self._arm: list[float] = self.arm.tolist()
        #: N, static preload of each secondary spring.
        self.P: float = self.Mb * self.g / n
        #: N, static force of each magnet (its weight share).
        self.F_static: float = self.m * self.g + self.P
        ctrl = e.controller
        self.F_ff: float = ctrl.feedforward_scale * self.F_static
        self.kp: float = ctrl.kp
        self.ki: float = ctrl.ki
        self.kd: float = ctrl.kd
        self.wc: float = ctrl.current_bandwidth
        self.coil_model: bool = ctrl.current_loop == "coil"
        self.eta_max: float = 1.5 * self.F_static / self.ki if self.ki > 0.0 else 0.0
        self.initial_gap: float = e.initial_gap
        self.size: int = 4 * n + 4
        n4 = 4 * n
        self.sl_z = slice(0, n)
        self.sl_v = slice(n, 2 * n)
        self.sl_i = slice(2 * n, 3 * n)
        self.sl_eta = slice(3 * n, n4)
        self.ix_zb, self.ix_vb, self.ix_th, self.ix_w = n4, n4 + 1, n4 + 2, n4 + 3
        # The parameters as the extension reads them, packed once (ems_kernels.PARAMETER_ORDER;
        # the derived constants computed exactly as rhs_list computes them).
        derived = {"n": float(n), "inv_ktot": 1.0 / self.Ktot, "two_k": 2.0 * self.K, "inv_m": 1.0 / self.m,
                   "coil_model": float(self.coil_model), "pitch": float(self.pitch)}
        self._kernel_params: FloatArray = np.array(
            [derived[k] if k in derived else getattr(self, k) for k in ems_kernels.PARAMETER_ORDER] + self._arm,
            dtype=float)
        self._kernel_params.setflags(write=False)

    @property
    def kernel_parameters(self) -> FloatArray:
        """The parameters packed as the extension reads them (``ems_kernels.PARAMETER_ORDER``, then
        the n magnet arms; read-only)."""
        return self._kernel_params

    @property
    def compiled(self) -> ModuleType | None:
        """The compiled twin of the integrations (:data:`.ems_kernels.compiled`, looked up at each
        call, so the instance stays picklable), or None: the Python loops run."""
        return ems_kernels.compiled

    # ------------------------------------------------------------------ equilibrium / reset
    @property
    def static_current(self) -> float:
        """A, i0 = c0 sqrt(F_st / (n_c K)): current per coil at the nominal equilibrium."""
        return self.c0 * math.sqrt(self.F_static / self.Ktot)

    def equilibrium_state(self) -> FloatArray:
        """State of exact static equilibrium at the nominal gap on an undeflected rail."""
        y = np.zeros(self.size)
        y[self.sl_i] = self.static_current
        if self.ki > 0.0:
            y[self.sl_eta] = (self.F_static - self.F_ff) / self.ki
        return y

    def initial_state(self) -> FloatArray:
        """State at reset: every magnet at ``initial_gap`` on an undeflected rail, body displaced
        with it (springs at their static length), at rest, η = 0 and the current at its
        reference (current loop settled). With initial_gap = nominal_gap and feedforward_scale = 1
        this is the exact equilibrium."""
        y = np.zeros(self.size)
        dz = self.initial_gap - self.c0
        y[self.sl_z] = dz
        y[self.ix_zb] = dz
        zero = np.zeros(self.n)
        y[self.sl_i] = self.outputs(y, zero, zero).current_reference
        return y

    # ------------------------------------------------------------------ right-hand side
    def rhs_list(
        self, y: list[float], zr: list[float], vr: list[float], aux: dict[str, list] | None = None
    ) -> tuple[list[float], int]:
        """y' for rail deflection zr (m) and rate vr (m/s) under each magnet (Python lists).

        The freewheel diode (i ≥ 0) and the anti-windup limit |η| ≤ η_max are applied as state
        clamps after each RK4 substep (:meth:`clamp_state`), not here.

        Args:
            aux: if given, filled with per-magnet outputs (keys as :class:`EmsOutputs`).

        Returns:
            (y', bit mask of the magnets whose chopper is saturated (bit j = magnet j)).
        """
        n = self.n
        c0 = self.c0
        kp, kd, ki, f_ff = self.kp, self.kd, self.ki, self.F_ff
        inv_ktot, i_max, wc = 1.0 / self.Ktot, self.i_max, self.wc
        R, two_k, u_max, ktot, f_sat = self.R, 2.0 * self.K, self.u_max, self.Ktot, self.F_sat
        coil = self.coil_model
        ks, cs, g, inv_m = self.ks, self.cs, self.g, 1.0 / self.m
        c_land, kc, dc = self.c_land, self.k_contact, self.d_contact
        arm = self._arm
        n4 = 4 * n
        zb, vb, th, w = y[n4], y[n4 + 1], y[n4 + 2], y[n4 + 3]
        base = self.P + ks * zb + cs * vb
        slope = ks * th + cs * w
        integrate_eta = ki > 0.0
        dy = [0.0] * self.size
        sum_s = 0.0
        sum_sa = 0.0
        sat_mask = 0
        for j in range(n):
            z = y[j]
            v = y[n + j]
            i = y[2 * n + j]
            e = z - zr[j]  # c − c0
            cdot = v - vr[j]
            c = e + c0
            ce = c if c > GAP_FLOOR else GAP_FLOOR
            fd = f_ff + kp * e + kd * cdot + ki * y[3 * n + j]
            limited = fd <= 0.0
            if limited:
                fd = 0.0
            i_ref = ce * math.sqrt(fd * inv_ktot)
            if i_ref > i_max:
                i_ref = i_max
                limited = True
            inv_ce = 1.0 / ce
            di = wc * (i_ref - i)
            q = i * inv_ce * cdot  # i ċ / c (A/s): motional EMF over L
            u = R * i + two_k * inv_ce * (di - q)  # = R i + L(c) (ω_c (i_ref − i) − i ċ / c)
            sat = u >= u_max or u <= -u_max
            if sat:
                sat_mask |= 1 << j
                if coil:
                    u_app = u_max if u > 0.0 else -u_max
                    di = ce * (u_app - R * i) / two_k + q
                    u = u_app
            # (unsaturated coil: L di/dt = u − R i + L q  <=>  di/dt = ω_c (i_ref − i) exactly)
            fm = i * inv_ce
            fm = ktot * fm * fm
            if fm > f_sat:
                fm = f_sat
            s = base + slope * arm[j] - ks * z - cs * v
            acc = g + (s - fm) * inv_m
            f_rail = fm
            if c < 0.0:  # pole face on the rail
                fc = kc * (-c) - dc * cdot
                if fc > 0.0:
                    acc += fc * inv_m
                    f_rail -= fc
            elif c > c_land:  # skids on the track
                fc = kc * (c - c_land) + dc * cdot
                if fc > 0.0:
                    acc -= fc * inv_m
                    f_rail += fc
            sum_s += s
            sum_sa += s * arm[j]
            dy[j] = v
            dy[n + j] = acc
            dy[2 * n + j] = di
            if integrate_eta:
                dy[3 * n + j] = e
            if aux is not None:
                aux["gap"].append(c)
                aux["gap_rate"].append(cdot)
                aux["current"].append(i)
                aux["current_reference"].append(i_ref)
                aux["current_limited"].append(limited)
                aux["voltage"].append(u)
                aux["voltage_saturated"].append(sat)
                aux["magnet_force"].append(fm)
                aux["rail_force"].append(f_rail)
                aux["secondary_force"].append(s)
        dy[n4] = vb
        dy[n4 + 1] = g - sum_s / self.Mb
        if self.pitch:
            dy[n4 + 2] = w
            dy[n4 + 3] = -sum_sa / self.Ib
        return dy, sat_mask

    def rhs(self, y: FloatArray, zr: FloatArray, vr: FloatArray) -> FloatArray:
        """numpy wrapper of :meth:`rhs_list`: y' (same layout as y)."""
        dy, _ = self.rhs_list(
            np.asarray(y, dtype=float).tolist(),
            np.asarray(zr, dtype=float).tolist(),
            np.asarray(vr, dtype=float).tolist(),
        )
        return np.asarray(dy)

    def outputs(self, y: FloatArray | list[float], zr: FloatArray | list[float],
                vr: FloatArray | list[float], use_compiled: bool = True) -> EmsOutputs:
        """Algebraic outputs (gap, current, voltage, forces, ...) at state y (the vehicle node
        reads them every step). ``use_compiled``: as :meth:`integrate` (the extension's
        ``outputs``: the right-hand side's C twin with the same values)."""
        kernel = getattr(ems_kernels.compiled, "outputs", None) if use_compiled else None
        if kernel is not None:
            rows, flags = np.empty((len(_OUTPUT_FIELDS), self.n)), np.empty((2, self.n), dtype=bool)
            kernel(self._kernel_params, y, zr, vr, rows, flags)
            fields = dict(zip(_OUTPUT_FIELDS, rows))
            fields.update(current_limited=flags[0], voltage_saturated=flags[1])     # the bool rows
            return frozen_record(EmsOutputs, **fields)
        keys = _OUTPUT_FIELDS
        aux: dict[str, list] = {k: [] for k in keys}
        self.rhs_list(_as_list(y), _as_list(zr), _as_list(vr), aux)
        arrays = {k: np.asarray(v, dtype=bool if k in ("current_limited", "voltage_saturated") else float)
                  for k, v in aux.items()}
        return EmsOutputs(**arrays)

    def rail_force_list(self, y: list[float], zr: list[float], vr: list[float],
                        use_compiled: bool = True) -> list[float]:
        """N, total force of each magnet on the rail, DOWNWARD positive: F_j − C_j + D_j, with
        F_j = min(n_c K (i_j/c_j)², F_sat) and the contact forces C_j, D_j (usually 0).
        ``use_compiled=False``: the Python loop even where the C twin is built."""
        if use_compiled and ems_kernels.compiled is not None:
            return ems_kernels.compiled.rail_forces(self._kernel_params, y, zr, vr)
        n = self.n
        out = [0.0] * n
        for j in range(n):
            c = self.c0 + y[j] - zr[j]
            ce = c if c > GAP_FLOOR else GAP_FLOOR
            f = y[2 * n + j] / ce
            f = self.Ktot * f * f
            if f > self.F_sat:
                f = self.F_sat
            if c < 0.0:
                fc = self.k_contact * (-c) - self.d_contact * (y[n + j] - vr[j])
                if fc > 0.0:
                    f -= fc
            elif c > self.c_land:
                fc = self.k_contact * (c - self.c_land) + self.d_contact * (y[n + j] - vr[j])
                if fc > 0.0:
                    f += fc
            out[j] = f
        return out

    def gap(self, y: FloatArray | list[float], zr: FloatArray | list[float]) -> FloatArray:
        """m, c_j = c0 + z_j − r_j."""
        n = self.n
        return self.c0 + np.asarray(y[:n], dtype=float) - np.asarray(zr, dtype=float)

    def clamp_state(self, y: list[float]) -> None:
        """In place: freewheel diode (i ≥ 0) and integral anti-windup (|η| ≤ η_max)."""
        n = self.n
        for k in range(2 * n, 3 * n):
            if y[k] < 0.0:
                y[k] = 0.0
        if self.ki > 0.0:
            lim = self.eta_max
            for k in range(3 * n, 4 * n):
                if y[k] > lim:
                    y[k] = lim
                elif y[k] < -lim:
                    y[k] = -lim

    # ------------------------------------------------------------------ integration
    def integrate(
        self, y: list[float], dt: float, zr0: list[float], vr: list[float], substeps: int,
        use_compiled: bool = True
    ) -> tuple[list[float], list[float], list[float], int]:
        """Advance y over dt with ``substeps`` classic RK4 steps (y is not modified).

        The rail input is held at constant velocity over the step: r(t+τ) = r(t) + ṙ(t) τ (a
        zero-order hold of the rail rate, consistent with the position; with ṙ = 0 it is the
        plain zero-order hold of the deflection).

        ``use_compiled=False``: the Python loop (the reference) even where the C twin is built;
        both give the same doubles (``_ems_kernels.c``).

        Returns:
            (y(t+dt), min gap and max gap per magnet seen at the substep boundaries (incl. the
            start), bit mask of the magnets whose chopper saturated at a substep start).
        """
        if use_compiled and ems_kernels.compiled is not None:
            return ems_kernels.compiled.integrate(self._kernel_params, y, dt, zr0, vr, substeps)
        n = self.n
        c0 = self.c0
        h = dt / substeps
        hh = 0.5 * h
        h6 = h / 6.0
        gmin = [c0 + y[j] - zr0[j] for j in range(n)]
        gmax = list(gmin)
        sat_any = 0
        rhs = self.rhs_list
        for k in range(substeps):
            tau = k * h
            r0 = [a + b * tau for a, b in zip(zr0, vr)]
            rm = [a + b * (tau + hh) for a, b in zip(zr0, vr)]
            r1 = [a + b * (tau + h) for a, b in zip(zr0, vr)]
            k1, sat = rhs(y, r0, vr)
            sat_any |= sat
            k2, _ = rhs([a + hh * b for a, b in zip(y, k1)], rm, vr)
            k3, _ = rhs([a + hh * b for a, b in zip(y, k2)], rm, vr)
            k4, _ = rhs([a + h * b for a, b in zip(y, k3)], r1, vr)
            y = [a + h6 * (b1 + 2.0 * (b2 + b3) + b4) for a, b1, b2, b3, b4 in zip(y, k1, k2, k3, k4)]
            self.clamp_state(y)
            for j in range(n):
                cj = c0 + y[j] - r1[j]
                if cj < gmin[j]:
                    gmin[j] = cj
                elif cj > gmax[j]:
                    gmax[j] = cj
        return y, gmin, gmax, sat_any

    def integrate_ramp(
        self, y: list[float], dt: float, r0: list[float], v0: list[float], r1: list[float],
        v1: list[float], substeps: int, use_compiled: bool = True
    ) -> tuple[list[float], list[float], list[float], int]:
        """As :meth:`integrate`, with the rail under each magnet and its rate each held linearly
        (first-order hold, as the guideway holds the magnet forces) between (r0, ṙ0) at t and
        (r1, ṙ1) at t + dt, s = τ/dt:

            r(τ) = (1 − s) r0 + s r1,      ṙ(τ) = (1 − s) ṙ0 + s ṙ1

        (the rail of the strong coupling step). Why not the cubic Hermite interpolant of
        (r, ṙ): it is more accurate for the resolved rail motion, but it overshoots on the rail
        modes above the Nyquist frequency of the step, and the strong lockstep map of the
        shipped car then grows at +0.013 1/s (ρ = 1 + 1.3e-5 at dt = 1 ms, a 1.1 kHz rail mode)
        where the coupled system decays; with this hold ρ = 1 − 1.6e-9, i.e. ln ρ / dt equals
        the monolithic max Re λ (−1.6e-6 1/s) to 1e-7 1/s (``maglev-guideway stability --dt``).
        ``use_compiled``: as :meth:`integrate`.
        """
        if use_compiled and ems_kernels.compiled is not None:
            return ems_kernels.compiled.integrate_ramp(self._kernel_params, y, dt, r0, v0, r1, v1, substeps)
        n = self.n
        c0 = self.c0
        h = dt / substeps
        hh = 0.5 * h
        h6 = h / 6.0
        inv_dt = 1.0 / dt
        dr = [b - a for a, b in zip(r0, r1)]
        dv = [b - a for a, b in zip(v0, v1)]

        def rail(tau: float) -> tuple[list[float], list[float]]:
            s = tau * inv_dt
            return [a + s * d for a, d in zip(r0, dr)], [a + s * d for a, d in zip(v0, dv)]

        gmin = [c0 + y[j] - r0[j] for j in range(n)]
        gmax = list(gmin)
        sat_any = 0
        rhs = self.rhs_list
        ra, va = list(r0), list(v0)
        for k in range(substeps):
            tau = k * h
            rm, vm = rail(tau + hh)
            rb, vb = (list(r1), list(v1)) if k == substeps - 1 else rail(tau + h)
            k1, sat = rhs(y, ra, va)
            sat_any |= sat
            k2, _ = rhs([a + hh * b for a, b in zip(y, k1)], rm, vm)
            k3, _ = rhs([a + hh * b for a, b in zip(y, k2)], rm, vm)
            k4, _ = rhs([a + h * b for a, b in zip(y, k3)], rb, vb)
            y = [a + h6 * (b1 + 2.0 * (b2 + b3) + b4) for a, b1, b2, b3, b4 in zip(y, k1, k2, k3, k4)]
            self.clamp_state(y)
            for j in range(n):
                cj = c0 + y[j] - rb[j]
                if cj < gmin[j]:
                    gmin[j] = cj
                elif cj > gmax[j]:
                    gmax[j] = cj
            ra, va = rb, vb
        return y, gmin, gmax, sat_any

    # ------------------------------------------------------------------ linearisation
    def active_states(self) -> NDArray[np.int_]:
        """Indices of the states that are dynamic (pitch dropped if disabled, η if k_i = 0)."""
        idx = list(range(0, 3 * self.n))
        if self.ki > 0.0:
            idx += list(range(3 * self.n, 4 * self.n))
        idx += [self.ix_zb, self.ix_vb]
        if self.pitch:
            idx += [self.ix_th, self.ix_w]
        return np.asarray(idx, dtype=int)

    def jacobian(self, y: FloatArray | None = None) -> FloatArray:
        """∂f/∂y by central differences at y (default: the nominal equilibrium), rigid rail.

        Steps are scaled per state kind (1e-8 m, 1e-7 m/s, 1e-6 A, 1e-10 m·s, 1e-9 rad,
        1e-8 rad/s), ~1e-6 of each state's working amplitude, where the truncation error
        (∝ h²) and the round-off (∝ ε/h) of the central difference are both below 1e-6
        relative. The full matrix over all states is returned; see :meth:`active_states`.
        """
        if y is None:
            y = self.equilibrium_state()
        n = self.n
        steps = np.empty(self.size)
        steps[self.sl_z] = 1e-8
        steps[self.sl_v] = 1e-7
        steps[self.sl_i] = 1e-6
        steps[self.sl_eta] = 1e-10
        steps[self.ix_zb] = 1e-8
        steps[self.ix_vb] = 1e-7
        steps[self.ix_th] = 1e-9
        steps[self.ix_w] = 1e-8
        zr = np.zeros(n)
        A = np.empty((self.size, self.size))
        for k in range(self.size):
            dp = np.array(y, dtype=float)
            dm = dp.copy()
            dp[k] += steps[k]
            dm[k] -= steps[k]
            A[:, k] = (self.rhs(dp, zr, zr) - self.rhs(dm, zr, zr)) / (2.0 * steps[k])
        return A

    def rail_jacobians(self, y: FloatArray | None = None) -> tuple[FloatArray, FloatArray]:
        """(∂f/∂r, ∂f/∂ṙ) by central differences (steps 1e-8 m, 1e-7 m/s) at y (default: the
        nominal equilibrium) on an undeflected rail: size × n each, the rail inputs of
        y' = f(y, r, ṙ) for the coupled linearisation."""
        if y is None:
            y = self.equilibrium_state()
        n = self.n
        zero = np.zeros(n)
        jr = np.empty((self.size, n))
        jv = np.empty((self.size, n))
        for j in range(n):
            e = np.zeros(n)
            e[j] = 1e-8
            jr[:, j] = (self.rhs(y, e, zero) - self.rhs(y, -e, zero)) / 2e-8
            e[j] = 1e-7
            jv[:, j] = (self.rhs(y, zero, e) - self.rhs(y, zero, -e)) / 2e-7
        return jr, jv

    def force_jacobians(self, y: FloatArray | None = None) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(∂F/∂y (n × size), ∂F/∂r, ∂F/∂ṙ (n × n)) of the rail force :meth:`rail_force_list`,
        by central differences (steps as :meth:`jacobian`), at y (default: the equilibrium)."""
        if y is None:
            y = self.equilibrium_state()
        n = self.n
        y = np.asarray(y, dtype=float)
        zero = [0.0] * n
        steps = np.full(self.size, 1e-8)
        steps[self.sl_v] = 1e-7
        steps[self.sl_i] = 1e-6
        steps[self.sl_eta] = 1e-10
        fy = np.empty((n, self.size))
        for k in range(self.size):
            dp, dm = y.copy(), y.copy()
            dp[k] += steps[k]
            dm[k] -= steps[k]
            fy[:, k] = (np.asarray(self.rail_force_list(dp.tolist(), zero, zero))
                        - np.asarray(self.rail_force_list(dm.tolist(), zero, zero))) / (2.0 * steps[k])
        fr = np.empty((n, n))
        fv = np.empty((n, n))
        yl = y.tolist()
        for j in range(n):
            e = [0.0] * n
            e[j] = 1e-8
            m = [-a for a in e]
            fr[:, j] = (np.asarray(self.rail_force_list(yl, e, zero)) - np.asarray(self.rail_force_list(yl, m, zero))) / 2e-8
            e[j] = 1e-7
            m = [-a for a in e]
            fv[:, j] = (np.asarray(self.rail_force_list(yl, zero, e)) - np.asarray(self.rail_force_list(yl, zero, m))) / 2e-7
        return fy, fr, fv

    def eigenvalues(self) -> NDArray[np.complex128]:
        """Eigenvalues (1/s) of the closed loop linearised at the nominal equilibrium.

        Kept per car (its packed parameters and equilibrium state define the right-hand side
        and the point exactly): a sweep builds one model per run, and the finite-difference
        Jacobian of the Python right-hand side costs ~15 ms."""
        def build() -> NDArray[np.complex128]:
            A = self.jacobian()
            idx = self.active_states()
            return np.linalg.eigvals(A[np.ix_(idx, idx)])
        packed = getattr(self, "_kernel_params", None)    # (a train borrows this method: built each time)
        if packed is None:
            return build()
        key = packed.tobytes() + np.asarray(self.equilibrium_state(), dtype=float).tobytes()
        return _EIGENVALUES.get(key, build).copy()


#: EmsDynamics.eigenvalues of the last few cars, by their parameters and equilibrium.
_EIGENVALUES: RecentResults[NDArray[np.complex128]] = RecentResults(8)


def _as_list(a: FloatArray | list[float]) -> list[float]:
    return a if isinstance(a, list) else np.asarray(a, dtype=float).tolist()
