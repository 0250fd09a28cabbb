"""A train: several EMS cars of the same kind coupled in a line, each with its own body (bounce,
pitch) on its own secondary suspension over its own magnets. numpy + the standard library, no ROS.

Layout (``train.cars`` = C cars of n magnets each, ``train.car_spacing`` = d). The vehicle
reference is the front of the lead car's magnet line. Car k = 1..C is the car that ``magnets`` and
``ems`` describe with its own reference (k − 1)·d behind the vehicle's, so its magnet j has the
offset

    offset_{k,j} = offset_j + (k − 1) d        (m, behind the vehicle reference)

and the name ``car<k>_<name_j>`` (one car: the names unchanged). d is the distance between the
reference points of consecutive cars — for identical cars the length of one car over its couplers
— and must be at least the magnet line's length (max offset − min offset + magnets.length), so the
footprints of adjacent cars do not overlap. The magnets are numbered car by car (car 1's first).

Equations: every car is :class:`~.ems.EmsDynamics` (docs/ems_vehicle.md §3.1) with its own state;
nothing couples the cars vertically (the inter-car couplers and gangways are left out: see
:class:`~.params.TrainParams`); they interact only through the guideway they load. The train's
state stacks the cars' the way one car stacks its magnets',

    y = [z (N), ż (N), i (N), η (N), (z_b, ż_b, θ, θ̇) of car 1, ..., of car C],   N = C n,

so that ``y[sl_z]``, ``y[sl_v]``, ``y[sl_i]``, ``y[sl_eta]`` are every magnet's, in the order of the
magnets, as for one car (what the monolithic run and the node read); the body indices ``ix_zb``,
``ix_vb``, ``ix_th``, ``ix_w`` are arrays with one entry per car. :class:`TrainDynamics` presents
the API of :class:`~.ems.EmsDynamics` over that state: the right-hand side, the RK4 integrations
(:meth:`~TrainDynamics.integrate`, :meth:`~TrainDynamics.integrate_ramp`: one car after the other,
each compiled where the extension is built; RK4 of a block-diagonal system is RK4 of each block,
so the train's step is exactly every car's own step), the rail forces, the clamps and, through
the same methods as one car, the linearisation (``jacobian``, ``eigenvalues``, ...) of the whole
train. The strong step (:func:`~.strong.solve_strong_step`) works on it unchanged: the guideway's
prediction couples every magnet of every car through S, S' (the cars on the same span load each
other's rail), and the Newton iteration solves the train's N forces together: where the extension
is built, in one call of its ``train_strong_solve`` (every car's integrations and rail forces on
one car's packed parameters, the sensitivities car by car: D_r, D_v are block diagonal, since
nothing couples the cars inside the vehicle), else through its numpy loop, each car's
integrations compiled.
"""
from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from operator import itemgetter
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .body import CarBody
from .ems import EmsDynamics
from .params import MagnetLayout, VehicleParams

__all__ = ["TrainDynamics", "car_names", "dynamics_of", "one_car", "train_magnets"]

FloatArray = NDArray[np.float64]


def car_names(params: VehicleParams) -> tuple[str, ...]:
    """The cars' names, ``car1`` ... ``car<C>`` (the prefixes of their body-motion entries)."""
    return tuple(f"car{k + 1}" for k in range(params.train.cars))


def train_magnets(params: VehicleParams) -> MagnetLayout:
    """The magnets of the whole vehicle: ``magnets`` for one car; for C > 1 cars every car's, car
    by car, car k's offsets shifted by (k − 1)·``train.car_spacing`` and its names prefixed
    ``car<k>_`` (module docstring)."""
    m, t = params.magnets, params.train
    if t.cars == 1:
        return m
    names = tuple(f"{car}_{name}" for car in car_names(params) for name in m.names)
    offsets = tuple(float(o) + k * t.car_spacing for k in range(t.cars) for o in m.offsets)
    return dataclasses.replace(m, names=names, offsets=offsets)


def one_car(params: VehicleParams) -> VehicleParams:
    """The parameters of one car of the train alone (``train.cars`` = 1): what every car's
    :class:`~.ems.EmsDynamics` is built of. A car's dynamics depend only on its magnets' offsets
    relative to each other (the arms a_j), so every car is this car, bitwise; where each car is
    along the train is the layout's (:func:`train_magnets`)."""
    return params if params.train.cars == 1 else dataclasses.replace(
        params, train=dataclasses.replace(params.train, cars=1))


def dynamics_of(params: VehicleParams) -> "EmsDynamics | TrainDynamics":
    """The EMS equations of motion of the vehicle: one car's :class:`~.ems.EmsDynamics`, or the
    :class:`TrainDynamics` of ``train.cars`` > 1 cars."""
    return EmsDynamics(params) if params.train.cars == 1 else TrainDynamics(params)


class TrainDynamics:
    """The EMS equations of motion of a train of identical cars (module docstring), with the API of
    :class:`~.ems.EmsDynamics` over the train's state.

    Attributes:
        cars: each car's :class:`~.ems.EmsDynamics` (every one the car of :func:`one_car`).
        n: magnets of the train (N = C n); ``per_car``: n.
        size: states, 4N + 4C.
        sl_z, sl_v, sl_i, sl_eta: slices of every magnet's z, ż, i, η.
        ix_zb, ix_vb, ix_th, ix_w: arrays (one index per car) of the bodies' z_b, ż_b, θ, θ̇.
        arm: m, each magnet's position ahead of its own car's centre of mass.
        The scalar parameters (c0, m, K, Ktot, P, F_static, ks, cs, Mb, Ib, ...) are the cars'
        (every car is the same kind).
    """

    def __init__(self, params: VehicleParams) -> None:
        count = params.train.cars
        self.cars: tuple[EmsDynamics, ...] = tuple(EmsDynamics(one_car(params)) for _ in range(count))
        first = self.cars[0]
        per = first.n
        self.per_car: int = per
        self.car_count: int = count
        n = count * per
        self.n: int = n
        for key in ("g", "c0", "m", "K", "Ktot", "R", "u_max", "i_max", "F_sat", "Mb", "Ib", "pitch", "ks", "cs",
                    "k_contact", "d_contact", "c_land", "P", "F_static", "F_ff", "kp", "ki", "kd", "wc",
                    "coil_model", "eta_max", "initial_gap"):
            setattr(self, key, getattr(first, key))
        self.arm: FloatArray = np.concatenate([c.arm for c in self.cars])
        self._arm: list[float] = self.arm.tolist()
        n4 = 4 * n
        self.size: int = n4 + 4 * count
        self.sl_z = slice(0, n)
        self.sl_v = slice(n, 2 * n)
        self.sl_i = slice(2 * n, 3 * n)
        self.sl_eta = slice(3 * n, n4)
        bodies = n4 + 4 * np.arange(count)
        self.ix_zb: NDArray[np.int_] = bodies
        self.ix_vb: NDArray[np.int_] = bodies + 1
        self.ix_th: NDArray[np.int_] = bodies + 2
        self.ix_w: NDArray[np.int_] = bodies + 3
        #: for each car, the indices of its own EmsDynamics state within the train's state
        self._index: tuple[list[int], ...] = tuple(self.car_state_index(k) for k in range(count))
        # split / join as C-level gathers (the per-step path: ~1 µs a car instead of list building)
        self._take = tuple(itemgetter(*idx) for idx in self._index)
        size = first.size
        order = [0] * self.size
        for k, idx in enumerate(self._index):
            for i, j in enumerate(idx):
                order[j] = k * size + i
        self._order = itemgetter(*order)
        #: each car's magnets in the train's per-magnet lists
        self._slices = tuple(slice(k * per, (k + 1) * per) for k in range(count))

    # ------------------------------------------------------------------ layout
    def car_state_index(self, k: int) -> list[int]:
        """The indices, in the train's state, of car k's (0-based) :class:`~.ems.EmsDynamics` state
        ``[z (n), ż (n), i (n), η (n), z_b, ż_b, θ, θ̇]``."""
        n, per = self.n, self.per_car
        lo = k * per
        idx: list[int] = []
        for block in range(4):
            idx += range(block * n + lo, block * n + lo + per)
        return idx + list(range(4 * n + 4 * k, 4 * n + 4 * k + 4))

    def split(self, y: Sequence[float]) -> list[list[float]]:
        """The cars' states (each in the :class:`~.ems.EmsDynamics` layout) of the train's state y."""
        return [list(take(y)) for take in self._take]

    def _split(self, y: Sequence[float]) -> list[tuple[float, ...]]:
        """:meth:`split` as tuples (what the per-step calls hand on: every integration copies its input)."""
        return [take(y) for take in self._take]

    def join(self, states: Sequence[Sequence[float]]) -> list[float]:
        """The train's state of the cars' states (the inverse of :meth:`split`)."""
        flat: list[float] = []
        for s in states:
            flat += s
        return list(self._order(flat))

    def _parts(self, v: list[float]) -> list[list[float]]:
        return [v[sl] for sl in self._slices]

    def car_bodies(self, magnet_length: float, names: tuple[str, ...] | None = None) -> tuple[CarBody, ...]:
        """Every car's :class:`~.body.CarBody` (floor over the ends of its magnet line and its centre
        of mass, :meth:`~.body.CarBody.of`), reading the car's states out of the train's."""
        names = names or tuple(f"car{k + 1}" for k in range(self.car_count))
        return tuple(CarBody.of(car, magnet_length, name, state_index=self._index[k])
                     for k, (car, name) in enumerate(zip(self.cars, names)))

    @property
    def compiled(self) -> Any:
        """The compiled twin of each car's integrations (:attr:`.ems.EmsDynamics.compiled`), or None."""
        return self.cars[0].compiled

    # ------------------------------------------------------------------ equilibrium / reset
    @property
    def static_current(self) -> float:
        """A, i0 per coil at the nominal equilibrium (every car's)."""
        return self.cars[0].static_current

    def equilibrium_state(self) -> FloatArray:
        """Every car in exact static equilibrium at the nominal gap on an undeflected rail."""
        return np.asarray(self.join([c.equilibrium_state().tolist() for c in self.cars]))

    def initial_state(self) -> FloatArray:
        """Every car's :meth:`~.ems.EmsDynamics.initial_state`."""
        return np.asarray(self.join([c.initial_state().tolist() for c in self.cars]))

    # ------------------------------------------------------------------ right-hand side
    def rhs_list(self, y: list[float], zr: list[float], vr: list[float],
                 aux: dict[str, list] | None = None) -> tuple[list[float], int]:
        """y' of the train (each car's :meth:`~.ems.EmsDynamics.rhs_list`) and the bit mask of the
        saturated choppers (bit j = magnet j of the train); ``aux`` filled magnet by magnet."""
        per = self.per_car
        dys, mask = [], 0
        for k, (car, yk, rk, vk) in enumerate(zip(self.cars, self.split(y), self._parts(zr), self._parts(vr))):
            dy, sat = car.rhs_list(yk, rk, vk, aux)
            dys.append(dy)
            mask |= sat << (k * per)
        return self.join(dys), mask

    def rail_force_list(self, y: list[float], zr: list[float], vr: list[float],
                        use_compiled: bool = True) -> list[float]:
        """N, every magnet's force on the rail (each car's :meth:`~.ems.EmsDynamics.rail_force_list`)."""
        out: list[float] = []
        for car, yk, sl in zip(self.cars, self._split(y), self._slices):
            out += car.rail_force_list(yk, zr[sl], vr[sl], use_compiled)
        return out

    # ------------------------------------------------------------------ integration
    def integrate(self, y: list[float], dt: float, zr0: list[float], vr: list[float], substeps: int,
                  use_compiled: bool = True) -> tuple[list[float], list[float], list[float], int]:
        """Every car's :meth:`~.ems.EmsDynamics.integrate` over dt (rail at constant rate)."""
        outs = [car.integrate(yk, dt, zr0[sl], vr[sl], substeps, use_compiled)
                for car, yk, sl in zip(self.cars, self._split(y), self._slices)]
        return self._joined(outs)

    def integrate_ramp(self, y: list[float], dt: float, r0: list[float], v0: list[float], r1: list[float],
                       v1: list[float], substeps: int, use_compiled: bool = True
                       ) -> tuple[list[float], list[float], list[float], int]:
        """Every car's :meth:`~.ems.EmsDynamics.integrate_ramp` over dt (rail held linearly)."""
        outs = [car.integrate_ramp(yk, dt, r0[sl], v0[sl], r1[sl], v1[sl], substeps, use_compiled)
                for car, yk, sl in zip(self.cars, self._split(y), self._slices)]
        return self._joined(outs)

    def _joined(self, outs: list[tuple[list[float], list[float], list[float], int]]
                ) -> tuple[list[float], list[float], list[float], int]:
        """The train's (y, gap min, gap max, saturation mask) of the cars' integrations."""
        flat: list[float] = []
        gmin: list[float] = []
        gmax: list[float] = []
        mask = 0
        for k, (y1, lo, hi, sat) in enumerate(outs):
            flat += y1
            gmin += lo
            gmax += hi
            mask |= sat << (k * self.per_car)
        return list(self._order(flat)), gmin, gmax, mask

    # ------------------------------------------------------------------ linearisation
    def active_states(self) -> NDArray[np.int_]:
        """Indices of the dynamic states (η dropped if k_i = 0, every car's pitch if disabled)."""
        n = self.n
        idx = list(range(0, 3 * n))
        if self.ki > 0.0:
            idx += list(range(3 * n, 4 * n))
        for k in range(self.car_count):
            idx += [int(self.ix_zb[k]), int(self.ix_vb[k])]
            if self.pitch:
                idx += [int(self.ix_th[k]), int(self.ix_w[k])]
        return np.asarray(idx, dtype=int)

    def outputs(self, y: Any, zr: Any, vr: Any, use_compiled: bool = True) -> Any:
        """:meth:`EmsDynamics.outputs` over the train's :meth:`rhs_list` (the extension's
        ``outputs`` takes one car body, so never compiled here)."""
        return EmsDynamics.outputs(self, y, zr, vr, use_compiled=False)  # type: ignore[arg-type]

    # The methods that only use the API above are one car's own (one implementation of each).
    rhs = EmsDynamics.rhs
    gap = EmsDynamics.gap
    clamp_state = EmsDynamics.clamp_state     # the stacked layout's i and η blocks: every car's
    jacobian = EmsDynamics.jacobian
    rail_jacobians = EmsDynamics.rail_jacobians
    force_jacobians = EmsDynamics.force_jacobians
    eigenvalues = EmsDynamics.eigenvalues

