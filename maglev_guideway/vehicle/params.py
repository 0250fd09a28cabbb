"""Typed, validated parameters of the vehicle model, loaded from a ROS 2 parameter YAML.

The YAML has the usual ROS 2 layout::

    vehicle_node:                  # or /**, or /ns/vehicle_node
      ros__parameters:
        controller: open_loop          # open_loop | ems
        start_position: 0.0            # m, reference (= front of the load) at t = 0
        ...

Nested mappings under ``ros__parameters`` are ROS parameters with dotted names
(``magnets.offsets`` ...); :func:`params_from_dict` accepts either the nested form or the flat
dotted form that ``rclpy`` hands out (``{"magnets.offsets": [...]}``).

Every key is declared once, as the metadata of its dataclass field (unit, range with open or
closed ends, choices, description: :func:`maglev_guideway.config.spec`); the generic walker
:func:`maglev_guideway.config.build` reads a mapping into the nested frozen dataclasses, and a few
explicit cross-field checks follow (:func:`_check_relations`). The node declares the same specs as
ROS parameters (:func:`vehicle_specs`).

Every value is checked on load. A bad value raises :class:`VehicleConfigError` (a
:class:`~maglev_guideway.config.ConfigError`, so a ``ValueError``) whose one-line message names the
dotted key, the offending value and the allowed range::

    ems.magnet.mass: invalid value -600.0; allowed: a number in (0, 100000] [kg]

Unknown keys are rejected by name, at every level (they are almost always typos). The only
other keys a file may hold are the vehicle node's own (:data:`VEHICLE_NODE_KEYS`, or those a
caller passes) and ROS's (``use_sim_time``, ``qos_overrides.*``); they are kept in
:attr:`VehicleParams.extra`.

SI units throughout: m, s, kg, N, A, V, Ω, rad.
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..config import ConfigError, ParamSpec, build, field_specs, flatten, read_parameter_file, spec, split_known
from .controllers import controller_names

__all__ = [
    "MU0",
    "VehicleConfigError",
    "MagnetLayout",
    "OpenLoopParams",
    "ElectromagnetParams",
    "CarBodyParams",
    "SecondaryParams",
    "GapControllerParams",
    "GapLimits",
    "ContactParams",
    "IntegratorParams",
    "EmsParams",
    "TrainParams",
    "VehicleParams",
    "load_vehicle_params",
    "params_from_dict",
    "vehicle_specs",
    "NODE_NAME",
    "VEHICLE_NODE_KEYS",
    "CONTROLLERS",
    "CURRENT_LOOPS",
]

#: Vacuum permeability μ0 (H/m). The SI value (4π·10⁻⁷ to 1e-9 relative since 2019).
MU0: float = 4.0e-7 * math.pi

#: Node name under which the parameters live in the YAML file.
NODE_NAME: str = "vehicle_node"

CONTROLLERS: tuple[str, ...] = controller_names()
CURRENT_LOOPS: tuple[str, ...] = ("coil", "first_order")

#: The vehicle node's own keys (``nodes/vehicle_node.py`` NODE_PARAMS), allowed in its file.
VEHICLE_NODE_KEYS: tuple[str, ...] = ("mode", "executor", "dt", "coupling", "realtime.thread_priority", "lead_steps",
                                      "after_end_s", "announce_end", "wait_warn_s", "start_timeout_s", "guideway_node",
                                      "summary_path")


class VehicleConfigError(ConfigError):
    """A vehicle parameter is missing, of the wrong type or out of its allowed range.

    The message always names the dotted parameter key (e.g. ``ems.magnet.mass``).
    """


# ---------------------------------------------------------------------------------------------
# Dataclasses
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class MagnetLayout:
    """Where the magnets (load patches) sit on the vehicle.

    Attributes:
        names: one name per magnet.
        offsets: m, centre of each magnet *behind* the vehicle reference (the front of the load):
            centre position x_j(t) = reference(t) − offsets[j].
        length: m, footprint of every magnet along the guideway; its force is spread uniformly
            over [x_j − length/2, x_j + length/2].
    """

    names: tuple[str, ...] = field(default=("patch",), metadata=spec(
        max_items=1000, description="one name per magnet, unique ([] = patch for one magnet, magnet_00, "
        "magnet_01, ... for more)"))
    offsets: tuple[float, ...] = field(default=(6.0,), metadata=spec(
        unit="m", low=0.0, high=1.0e4, min_items=1, max_items=1000,
        description="centre of each magnet behind the vehicle reference (the front of the load); each "
        ">= magnets.length/2, so the footprint lies behind the reference"))
    length: float = field(default=12.0, metadata=spec(
        unit="m", low=0.0, low_open=True, high=100.0, description="footprint of every magnet along the guideway"))

    @property
    def count(self) -> int:
        """Number of magnets."""
        return len(self.offsets)


@dataclass(frozen=True)
class OpenLoopParams:
    """Open-loop (prescribed) load.

    Attributes:
        force_per_length: N/m, f_m; each magnet applies force_per_length × magnets.length (N),
            downward on the rail, constant in time. Default: Wang et al. (2007) §5.2, 22 400 N/m.
    """

    force_per_length: float = field(default=22400.0, metadata=spec(
        unit="N/m", low=0.0, high=1.0e7, description="f_m; each magnet applies f_m * magnets.length, constant"))


@dataclass(frozen=True)
class ElectromagnetParams:
    """One levitation unit (a "magnet" of the merged line).

    Each merged magnet stands for ``coils`` identical electromagnets (left and right rail of one
    levitation point, merged as the guideway merges the two rails) that share gap and current.

    Attributes:
        mass: kg, levitated unsprung mass per merged magnet (electromagnets + share of the
            module/bogie frame), below the secondary suspension.
        turns: number of turns N of one electromagnet coil.
        pole_area: m², area A of ONE pole face of one electromagnet (U-core, two poles in series).
        coils: number of identical electromagnets merged into this magnet (2 = left + right).
        resistance: Ω, R of one coil.
        max_voltage: V, chopper output limit (symmetric, ±max_voltage).
        max_current: A, largest current the chopper delivers (current reference clipped to it).
        saturation_flux_density: T, B_sat; the air-gap flux density B = μ0 N i / (2c) is capped
            at B_sat in the force law (iron saturation), F ≤ coils·A·B_sat²/μ0.
    """

    mass: float = field(default=600.0, metadata=spec(
        unit="kg", low=0.0, low_open=True, high=1.0e5, description="levitated unsprung mass per merged magnet"))
    turns: int = field(default=360, metadata=spec(low=1, high=100000, description="turns N of one coil"))
    pole_area: float = field(default=0.028, metadata=spec(
        unit="m^2", low=0.0, low_open=True, high=10.0, description="area A of one pole face of one electromagnet"))
    coils: int = field(default=2, metadata=spec(
        low=1, high=64, description="identical electromagnets merged into one magnet (2 = left + right)"))
    resistance: float = field(default=1.2, metadata=spec(
        unit="ohm", low=0.0, low_open=True, high=1.0e3, description="resistance R of one coil"))
    max_voltage: float = field(default=330.0, metadata=spec(
        unit="V", low=0.0, low_open=True, high=1.0e5, description="chopper output limit (+-)"))
    max_current: float = field(default=80.0, metadata=spec(
        unit="A", low=0.0, low_open=True, high=1.0e5, description="largest current the chopper delivers"))
    saturation_flux_density: float = field(default=1.6, metadata=spec(
        unit="T", low=0.0, low_open=True, high=10.0, description="B_sat, air-gap flux density cap (iron saturation)"))

    @property
    def force_constant(self) -> float:
        """K = μ0 N² A / 4 (N·m²/A²) of ONE coil: F = K (i/c)² (Sinha 1987)."""
        return MU0 * self.turns**2 * self.pole_area / 4.0

    @property
    def total_force_constant(self) -> float:
        """coils × K (N·m²/A²): force of the merged magnet F = coils·K (i/c)²."""
        return self.coils * self.force_constant

    def inductance(self, gap: float) -> float:
        """L(c) = μ0 N² A / (2c) = 2K/c (H) of one coil at gap c (m), iron reluctance neglected."""
        return 2.0 * self.force_constant / gap

    @property
    def saturation_force(self) -> float:
        """N, largest force of the merged magnet: coils · A · B_sat² / μ0 (two poles of area A)."""
        return self.coils * self.pole_area * self.saturation_flux_density**2 / MU0


@dataclass(frozen=True)
class CarBodyParams:
    """Rigid car body on the secondary suspension.

    Attributes:
        mass: kg, sprung mass (car body + passengers).
        pitch_inertia: kg·m², about the lateral axis through the centre of mass, which sits at the
            mean of the magnet positions (so every magnet carries the same static load).
        pitch: include the pitch degree of freedom (otherwise bounce only).
    """

    mass: float = field(default=21400.61, metadata=spec(
        unit="kg", low=0.0, low_open=True, high=1.0e6, description="sprung mass (car body + passengers)"))
    pitch_inertia: float = field(default=4.0e5, metadata=spec(
        unit="kg*m^2", low=0.0, low_open=True, high=1.0e9, description="pitch inertia about the centre of mass"))
    pitch: bool = field(default=True, metadata=spec(description="include the pitch degree of freedom"))


@dataclass(frozen=True)
class SecondaryParams:
    """Secondary suspension, one spring + damper between each merged magnet and the car body.

    Attributes:
        stiffness: N/m, per merged magnet.
        damping: N·s/m, per merged magnet.
    """

    stiffness: float = field(default=84500.0, metadata=spec(
        unit="N/m", low=0.0, low_open=True, high=1.0e9, description="secondary spring per merged magnet"))
    damping: float = field(default=6700.0, metadata=spec(
        unit="N*s/m", low=0.0, high=1.0e8, description="secondary damper per merged magnet"))


@dataclass(frozen=True)
class GapControllerParams:
    """Gap (outer) loop and current (inner) loop.

    Gap loop, per magnet, with e = c − c0 (m), ė = dc/dt and η = ∫e dt:
        F_d = s_ff·F_static + kp·e + kd·ė + ki·η,   i_ref = c·sqrt(F_d / (coils·K))
    (the square-root inversion of the force law; F_static = weight carried by the magnet).

    Attributes:
        kp: N/m, proportional gain on the gap error.
        ki: N/(m·s), integral gain.
        kd: N·s/m, derivative gain (on the measured gap rate).
        feedforward_scale: 1, s_ff; 1 = the static force feed-forward is exact (the nominal gap is
            the equilibrium without integral action); ≠ 1 models a wrong payload estimate.
        current_loop: ``coil`` (coil ODE L(c)di/dt = u − Ri + motional EMF, with a current
            controller and voltage saturation) or ``first_order`` (ideal di/dt = ω_c (i_ref − i)).
        current_bandwidth: rad/s, ω_c of the current loop (both models; exact for ``coil`` while
            the voltage is not saturated).
    """

    kp: float = field(default=1.5e6, metadata=spec(
        unit="N/m", low=0.0, high=1.0e10, description="proportional gain on the gap error"))
    ki: float = field(default=7.5e6, metadata=spec(
        unit="N/(m*s)", low=0.0, high=1.0e12, description="integral gain on the gap error"))
    kd: float = field(default=4.2e4, metadata=spec(
        unit="N*s/m", low=0.0, high=1.0e9, description="derivative gain (on the measured gap rate)"))
    feedforward_scale: float = field(default=1.0, metadata=spec(
        unit="1", low=0.0, high=2.0, description="s_ff, scale of the static force feed-forward"))
    current_loop: str = field(default="coil", metadata=spec(
        choices=CURRENT_LOOPS, description="coil (coil ODE, voltage limit) or first_order (ideal)"))
    current_bandwidth: float = field(default=500.0, metadata=spec(
        unit="rad/s", low=0.0, low_open=True, high=1.0e5, description="omega_c of the current loop"))


@dataclass(frozen=True)
class GapLimits:
    """Gap limits for the status check.

    Attributes:
        min: m, at or below: magnet touches the rail (``contact``).
        max: m, at or above: levitation lost / skids on the guideway (``over_max``).
    """

    min: float = field(default=0.0, metadata=spec(
        unit="m", low=-0.01, high=0.05, description="gap at or below which the magnet touches the rail"))
    max: float = field(default=0.020, metadata=spec(
        unit="m", low=0.0, low_open=True, high=0.2, description="gap at or above which levitation is lost "
        "(> ems.gap_limits.min)"))


@dataclass(frozen=True)
class ContactParams:
    """Penalty contact, so that the model stays finite past the gap limits.

    Two one-sided spring–dampers per magnet: the magnet's pole face on the rail (gap < 0) and the
    landing skids of the levitation module on the track (gap > landing_gap). Each pushes the
    magnet and the rail apart / together with k·penetration + d·penetration rate (never pulling).

    Attributes:
        stiffness: N/m, k (default 1e8: 0.27 mm for the static load of one magnet).
        damping: N·s/m, d (default 2.45e5: damping ratio 0.5 with the 600 kg magnet).
        landing_gap: m, gap at which the skids touch the track.
    """

    stiffness: float = field(default=1.0e8, metadata=spec(
        unit="N/m", low=0.0, low_open=True, high=1.0e12, description="penalty contact stiffness"))
    damping: float = field(default=2.45e5, metadata=spec(
        unit="N*s/m", low=0.0, high=1.0e10, description="penalty contact damping"))
    landing_gap: float = field(default=0.020, metadata=spec(
        unit="m", low=0.0, low_open=True, high=0.2, description="gap at which the landing skids touch the track "
        "(> ems.nominal_gap)"))


@dataclass(frozen=True)
class IntegratorParams:
    """Time integration of the EMS ODE.

    Attributes:
        substeps: classic RK4 substeps per call of ``step(dt, ...)``.
    """

    substeps: int = field(default=2, metadata=spec(low=1, high=1000, description="classic RK4 substeps per step"))


@dataclass(frozen=True)
class EmsParams:
    """Everything the ``ems`` controller needs. Defaults: see ``docs/ems_vehicle.md``."""

    gravity: float = field(default=9.81, metadata=spec(
        unit="m/s^2", low=0.0, low_open=True, high=30.0, description="gravitational acceleration"))
    nominal_gap: float = field(default=0.008, metadata=spec(
        unit="m", low=0.0, low_open=True, high=0.2, high_open=True,
        description="c0, the controlled gap (strictly inside ems.gap_limits)"))
    initial_gap: float = field(default=0.008, metadata=spec(
        unit="m", low=0.0, low_open=True, high=0.2, high_open=True,
        description="gap at reset (strictly inside ems.gap_limits; not given: ems.nominal_gap)"))
    magnet: ElectromagnetParams = field(default_factory=ElectromagnetParams)
    car_body: CarBodyParams = field(default_factory=CarBodyParams)
    secondary: SecondaryParams = field(default_factory=SecondaryParams)
    controller: GapControllerParams = field(default_factory=GapControllerParams)
    gap_limits: GapLimits = field(default_factory=GapLimits)
    contact: ContactParams = field(default_factory=ContactParams)
    integrator: IntegratorParams = field(default_factory=IntegratorParams)


@dataclass(frozen=True)
class TrainParams:
    """A train: ``cars`` identical cars coupled in a line (``vehicle/train.py``; docs/ems_vehicle.md §9).

    What is shared: every car is the one that ``magnets`` and ``ems`` describe (the same magnets,
    body, secondary suspension, controllers and limits), and all run on the one kinematics
    (``speed``; ``start_position`` and ``end_position`` are the lead car's reference, the front of
    its magnet line). What is each car's own: its state (magnets, currents, gap integrals, the
    body's bounce and pitch) and its gap status (the vehicle's status is the whole train's). Car k
    (k = 1: the lead car) has its magnets at offset_j + (k − 1)·car_spacing behind the vehicle
    reference. The cars are not coupled vertically (couplers and gangways left out: they act
    only through the relative motion of the car ends, and a coupler with pinned heads transmits no
    moment, so each car keeps its own bounce and pitch); they interact through the guideway.

    Attributes:
        cars: number of cars (1: one car, the vehicle as without this section). Only the ``ems``
            controller has cars.
        car_spacing: m, distance between the REFERENCE POINTS of consecutive cars (the fronts of
            their magnet lines), i.e. the length of one car over its couplers; at least the length
            of the magnet line (max offset − min offset + magnets.length), so that the cars'
            footprints do not overlap. The gap between consecutive magnet lines is car_spacing
            minus that length.
    """

    cars: int = field(default=1, metadata=spec(
        low=1, high=20, description="number of identical cars coupled in a line (1: one car; ems only)"))
    car_spacing: float = field(default=16.0, metadata=spec(
        unit="m", low=0.0, low_open=True, high=1000.0,
        description="distance between the reference points (fronts of the magnet lines) of consecutive cars, "
        ">= the magnet line's length (max offset - min offset + magnets.length)"))


@dataclass(frozen=True)
class VehicleParams:
    """All vehicle parameters.

    Attributes:
        controller: ``open_loop`` or ``ems``.
        start_position: m, reference (front of the load) at t = 0 (time since reset).
        speed: m/s, constant longitudinal speed.
        end_position: m, the run is over once the reference has passed it.
        duration: s of sim time after which the run is over (0: no limit), e.g. a standstill test.
        magnets: layout of the magnets.
        open_loop: open-loop load (used when controller = open_loop).
        ems: EMS vehicle (used when controller = ems; always validated).
        train: the cars of the vehicle (one, or a train of identical EMS cars).
        extra: the node's own and ROS's keys of the file, passed through for the node.
    """

    controller: str = field(default="open_loop", metadata=spec(
        choices=CONTROLLERS, description="open_loop (prescribed load) or ems (levitation control)"))
    start_position: float = field(default=0.0, metadata=spec(
        unit="m", low=-1.0e6, high=1.0e6, description="reference (front of the load) at t = 0"))
    speed: float = field(default=27.78, metadata=spec(
        unit="m/s", low=0.0, high=200.0, description="constant longitudinal speed"))
    end_position: float = field(default=36.0, metadata=spec(
        unit="m", low=-1.0e6, high=1.0e6, description="the run is over once the reference has passed it "
        "(> start_position)"))
    duration: float = field(default=0.0, metadata=spec(
        unit="s", low=0.0, high=1.0e6, description="the run is over after this much sim time, whichever of "
        "duration and end_position comes first (0 = no limit: end_position alone; speed 0 needs one)"))
    magnets: MagnetLayout = field(default_factory=MagnetLayout)
    open_loop: OpenLoopParams = field(default_factory=OpenLoopParams)
    ems: EmsParams = field(default_factory=EmsParams)
    train: TrainParams = field(default_factory=TrainParams)
    extra: Mapping[str, Any] = field(default_factory=dict)

    @property
    def total_weight(self) -> float:
        """N, weight the EMS vehicle puts on the guideway: g·(n·m_magnet + m_body) per car, times
        ``train.cars``."""
        e = self.ems
        return self.train.cars * e.gravity * (self.magnets.count * e.magnet.mass + e.car_body.mass)


# ---------------------------------------------------------------------------------------------
# Loading
# ---------------------------------------------------------------------------------------------
#: Top-level names of the vehicle's own keys (``magnets`` stands for ``magnets.*``).
_TOP_LEVEL = tuple(f.name for f in dataclasses.fields(VehicleParams) if f.name != "extra")
_TOP_LEVEL_TEXT = tuple(f"{name}.*" if dataclasses.is_dataclass(getattr(VehicleParams(), name)) else name
                        for name in _TOP_LEVEL)


def vehicle_specs() -> list[ParamSpec]:
    """Every vehicle key (dotted), with its kind, unit, range, description and default, from the
    dataclass field metadata: what ``vehicle_node`` declares as ROS parameters."""
    return field_specs(VehicleParams)


def load_vehicle_params(path: str | Path, node_name: str = NODE_NAME,
                        node_keys: Iterable[str] | None = None) -> VehicleParams:
    """Load and validate vehicle parameters from a ROS 2 parameter YAML file.

    Args:
        path: YAML file with ``<node_name>: ros__parameters: {...}`` (also ``/**`` and
            ``/ns/<node_name>``; a bare mapping of the parameters, without the two wrapper levels,
            is accepted as well).
        node_name: the node's name.
        node_keys: the node's own keys the file may hold besides the vehicle's and ROS's;
            ``None``: :data:`VEHICLE_NODE_KEYS`.

    Raises:
        VehicleConfigError: the file cannot be read or parsed, has no section for the node, or a
            parameter is unknown or invalid (the message names the file or the key, the value and
            the allowed range).
    """
    try:
        flat = read_parameter_file(path, node_name, bare=True)
    except ConfigError as exc:
        raise VehicleConfigError(str(exc)) from None
    return params_from_dict(flat, node_keys, source=str(path))


def params_from_dict(data: Mapping[str, Any], node_keys: Iterable[str] | None = None,
                     source: str = "") -> VehicleParams:
    """Validate a (nested or dotted-key) parameter mapping and build :class:`VehicleParams`.

    Args:
        data: the ``ros__parameters`` mapping, nested or dotted.
        node_keys: the node's own keys allowed besides the vehicle's and ROS's (kept in
            :attr:`VehicleParams.extra`); ``None``: :data:`VEHICLE_NODE_KEYS`.
        source: the file name, for the unknown-key message.

    Raises:
        VehicleConfigError: a parameter is unknown or invalid.
    """
    if not isinstance(data, Mapping):
        raise VehicleConfigError(f"ros__parameters: invalid value {data!r}; allowed: a mapping of parameters")
    node = frozenset(VEHICLE_NODE_KEYS if node_keys is None else node_keys)
    try:
        groups = split_known(
            flatten(data), {"vehicle": lambda k: k.split(".", 1)[0] in _TOP_LEVEL, "node": node},
            what="vehicle parameter", source=source,
            hint=f"the vehicle's ({', '.join(_TOP_LEVEL_TEXT)}), the node's ({', '.join(sorted(node)) or 'none'})")
    except ConfigError as exc:
        raise VehicleConfigError(str(exc)) from None
    flat = groups["vehicle"]
    names_given = flat.get("magnets.names")
    if names_given is None or (isinstance(names_given, (list, tuple)) and not names_given):
        flat.pop("magnets.names", None)   # not given or empty: made from the number of offsets below
    params = build(VehicleParams, flat, what="vehicle parameter", error=VehicleConfigError)
    # defaults that depend on other keys
    if "ems.initial_gap" not in flat:
        params = dataclasses.replace(params, ems=dataclasses.replace(params.ems, initial_gap=params.ems.nominal_gap))
    if "magnets.names" not in flat:
        n = params.magnets.count
        names = ("patch",) if n == 1 else tuple(f"magnet_{j:02d}" for j in range(n))
        params = dataclasses.replace(params, magnets=dataclasses.replace(params.magnets, names=names))
    _check_relations(params, names_given="magnets.names" in flat)
    if params.controller == "ems":
        _check_levitation_capacity(params.ems, params.magnets)
    return dataclasses.replace(params, extra={**groups["node"], **groups["ros"]})


# ---------------------------------------------------------------------------------------------
# Cross-field checks (after the walk; each names the key, the value and the allowed range)
# ---------------------------------------------------------------------------------------------
def _fail(key: str, value: Any, allowed: str, reason: str = "") -> VehicleConfigError:
    extra = f" ({reason})" if reason else ""
    return VehicleConfigError(f"{key}: invalid value {value!r}{extra}; allowed: {allowed}")


def _check_relations(p: VehicleParams, names_given: bool = True) -> None:
    """end_position > start_position; magnet offsets and names; the train's cars; gap limits,
    nominal, initial and landing gaps in order."""
    if p.end_position <= p.start_position:
        raise _fail("end_position", p.end_position, f"> start_position ({p.start_position:g}) [m]")
    m = p.magnets
    for j, offset in enumerate(m.offsets):
        if offset < m.length / 2.0:
            raise _fail(f"magnets.offsets[{j}]", offset, f">= {m.length / 2.0:g} [m] (offset >= magnets.length/2, "
                        "so the footprint lies behind the reference = front of the load)")
    if names_given:
        if len(m.names) != len(m.offsets):
            raise _fail("magnets.names", list(m.names), f"exactly one per magnets.offsets entry ({len(m.offsets)})",
                        f"{len(m.names)} entries")
        for j, name in enumerate(m.names):
            if not name.strip():
                raise _fail(f"magnets.names[{j}]", name, "a non-empty string")
        if len(set(m.names)) != len(m.names):
            raise _fail("magnets.names", list(m.names), "unique names")
    t = p.train
    if t.cars > 1:
        if p.controller != "ems":
            raise _fail("train.cars", t.cars, f"1 for controller = {p.controller} (a train is of EMS cars)")
        line = max(m.offsets) - min(m.offsets) + m.length
        if t.car_spacing < line:
            raise _fail("train.car_spacing", t.car_spacing, f">= {line:g} [m], the length of one car's magnet "
                        "line (max offset - min offset + magnets.length), so the cars' footprints do not overlap")
    e = p.ems
    g = e.gap_limits
    if g.max <= g.min:
        raise _fail("ems.gap_limits.max", g.max, f"> ems.gap_limits.min ({g.min:g}) [m]")
    inside = f"a number in ({max(g.min, 0.0):g}, {g.max:g}) [m] (strictly inside ems.gap_limits and > 0)"
    for key, gap in (("ems.nominal_gap", e.nominal_gap), ("ems.initial_gap", e.initial_gap)):
        if not max(g.min, 0.0) < gap < g.max:
            raise _fail(key, gap, inside)
    if e.contact.landing_gap <= e.nominal_gap:
        raise _fail("ems.contact.landing_gap", e.contact.landing_gap,
                    f"> ems.nominal_gap ({e.nominal_gap:g}) [m]")


def _check_levitation_capacity(ems: EmsParams, magnets: MagnetLayout) -> None:
    """The static current and voltage at the nominal gap must be within the chopper limits."""
    n = magnets.count
    f_static = ems.gravity * (ems.magnet.mass + ems.car_body.mass / n)
    ktot = ems.magnet.total_force_constant
    i0 = ems.nominal_gap * math.sqrt(f_static / ktot)
    if i0 >= ems.magnet.max_current:
        raise _fail("ems.magnet.max_current", ems.magnet.max_current,
                    f"> the static current {i0:.4g} A needed at ems.nominal_gap = {ems.nominal_gap:g} m "
                    f"(static force {f_static:.6g} N per magnet)")
    f_sat = ems.magnet.saturation_force
    if f_sat <= f_static:
        b_min = math.sqrt(f_static * MU0 / (ems.magnet.coils * ems.magnet.pole_area))
        raise _fail("ems.magnet.saturation_flux_density", ems.magnet.saturation_flux_density,
                    f"> {b_min:.4g} T, the flux density that carries the static force {f_static:.6g} N per magnet")
    u0 = ems.magnet.resistance * i0
    if u0 >= ems.magnet.max_voltage:
        raise _fail("ems.magnet.max_voltage", ems.magnet.max_voltage,
                    f"> R·i0 = {u0:.4g} V, the static voltage at the nominal gap")
