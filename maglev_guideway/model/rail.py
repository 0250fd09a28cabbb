"""The rail under the magnets: the structural deflection plus the guideway irregularity.

The one composition of the package's rail readout. A magnet of footprint l centred at x, moving
at v, reads the rail position

    r(x) = d̄(x) + ū(x),          ṙ = d̄̇ + v·dū/dx

with d̄ the footprint mean of the rail's deflection and d̄̇ its total rate (transport term of the
moving footprint included: :meth:`~.interface.InterfaceJacobian.rail`), ū the footprint mean of
the irregularity u(x) and v·dū/dx its transport rate (:class:`~.irregularity.MagnetReadout`).
Both are SI (m, m/s) and **downward positive**; x along the guideway from the start of span 1.
The irregularity is the rail's deviation from its design line, fixed in space (a track
irregularity, as in the vehicle–bridge models of L. Frýba, *Dynamics of Railway Bridges*,
Thomas Telford, London 1996), so it adds nothing to the guideway's equations: the loads, the
state and its step are the structure's alone.

The strong coupling's prediction of one step (:meth:`RailUnderMagnets.predict`): with the
magnets at x_{k+1} = x_k + v·dt,

    r_{k+1} = r̂_{k+1} + ū(x_{k+1}) + S (F_{k+1} − F_k),   ṙ_{k+1} = ṙ̂_{k+1} + v·dū/dx(x_{k+1}) + S' (F_{k+1} − F_k)

The irregularity does not depend on the force, so the sensitivities S, S' are the structure's
(:mod:`.interface`). With ``irregularity.type: none`` (or a profile that is identically zero)
nothing is added: every result is the structure's, bit for bit.

:func:`rail_under_magnets` builds the composition from :class:`~.parameters.GuidewayParameters`;
the guideway node (:class:`maglev_guideway.nodes.guideway_core.GuidewaySim`, both modes), the
monolithic coupled run (:mod:`maglev_guideway.studies.coupled`) and the replay of a bag
(:mod:`maglev_guideway.replay`) read the rail through it, so the same profile comes out of all.
"""
from __future__ import annotations

import math
from dataclasses import replace
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike

from ..recent import RecentResults
from .integrators import Stepper
from .interface import InterfaceJacobian, RailPrediction
from .irregularity import IrregularityProfile, MagnetReadout, profile_from_flat, sample_spacing
from .line import LineInterface, LineStepper
from .parameters import GuidewayParameters
from .structure import FloatArray, LinearGuideway

__all__ = ["StructuralReadout", "RailUnderMagnets", "irregularity_profile", "magnet_irregularity",
           "with_irregularity", "rail_under_magnets", "irregularity_summary"]


class StructuralReadout(Protocol):
    """What the composition needs of the structure (:class:`~.interface.InterfaceJacobian`'s API)."""

    exact: bool
    stepper: Stepper
    guideway: LinearGuideway
    dt: float
    length: float

    def rail(self, position: ArrayLike, speed: ArrayLike) -> tuple[FloatArray, FloatArray]: ...

    def predict(self, position: ArrayLike, speed: ArrayLike, force: ArrayLike) -> RailPrediction: ...

    def step_strong(self, position: ArrayLike, speed: ArrayLike, force_start: ArrayLike,
                    force_end: ArrayLike) -> None: ...

    def readout_rows(self, position: ArrayLike, speed: ArrayLike) -> tuple[FloatArray, FloatArray]: ...


def irregularity_profile(params: GuidewayParameters) -> IrregularityProfile:
    """u(x) of the ``irregularity.*`` keys of ``params`` (span effects on ``span_length``, over
    every span of the line unless ``irregularity.spans`` says otherwise).

    A relative ``irregularity.file`` is relative to the working directory here
    (:func:`~.parameters.load_config` has made a parameter file's one absolute).

    The profiles of the last few distinct settings are kept (a profile is immutable; a random
    one's synthesis by inverse FFT costs ~20 ms, which a sweep of many runs over one profile
    would otherwise pay per run); a profile read from a file is read afresh each time.

    Raises:
        ConfigError: naming the key, the value and the allowed range (or the CSV file and line).
    """
    values = params.irregularity_values()

    def build() -> IrregularityProfile:
        return profile_from_flat(values, params.span_length, spans=params.spans)
    if "file" in str(values.get("type", "")):
        return build()
    return _PROFILES.get((repr(sorted(values.items())), float(params.span_length), int(params.spans)), build)


#: The profiles :func:`irregularity_profile` keeps, by their settings.
_PROFILES: RecentResults[IrregularityProfile] = RecentResults(8)


def magnet_irregularity(params: GuidewayParameters, magnet_length: float,
                        profile: IrregularityProfile | None = None) -> MagnetReadout | None:
    """The irregularity under magnets of footprint ``magnet_length`` (m): a
    :class:`~.irregularity.MagnetReadout` reading (ū, v·dū/dx), or None when u ≡ 0."""
    profile = irregularity_profile(params) if profile is None else profile
    if profile.is_zero:
        return None
    return MagnetReadout(profile, [float(magnet_length)])


def with_irregularity(irregularity: MagnetReadout | None, position: ArrayLike, speed: ArrayLike,
                      deflection: FloatArray, rate: FloatArray) -> tuple[FloatArray, FloatArray]:
    """The composition itself: (d̄ + ū, d̄̇ + v·dū/dx) under magnets at ``position`` (m) moving at
    ``speed`` (m/s), given the structural ``deflection`` (m) and ``rate`` (m/s) there (arrays of
    the shape of ``position``). ``irregularity`` None: the structural arrays, untouched."""
    if irregularity is None:
        return deflection, rate
    u, u_rate = irregularity(np.asarray(position, dtype=float), speed)   # speed: scalar or per magnet
    return deflection + u, rate + u_rate


class RailUnderMagnets:
    """Structural readout + irregularity: the rail position under the magnets (module docstring).

    Has the API of :class:`~.interface.InterfaceJacobian` (``rail``, ``predict``,
    ``step_strong``, ``readout_rows``, ``exact``; any other attribute, e.g. ``unit_features``
    or ``operators``, is the structure's), so it replaces it wherever the rail under the
    magnets is read. ``readout_rows`` (R, R') are the structure's: the irregularity is
    an offset independent of the state, r = R w + ū, ṙ = R' w + v·dū/dx.

    Args:
        structure: the structural readout (an :class:`~.interface.InterfaceJacobian`).
        irregularity: the irregularity under the magnets (:func:`magnet_irregularity`), or None
            for the smooth rail (nothing is added).
    """

    def __init__(self, structure: StructuralReadout, irregularity: MagnetReadout | None = None) -> None:
        self.structure = structure
        self.irregularity = None if irregularity is None or irregularity.is_zero else irregularity
        self.stepper = structure.stepper
        self.guideway = structure.guideway
        self.dt = float(structure.dt)
        self.length = float(structure.length)

    def __getattr__(self, name: str) -> Any:
        """Anything else of the structure (its caches and operators: the composition is a drop-in)."""
        if name == "structure":          # not set yet (unpickling, a failed __init__)
            raise AttributeError(name)
        return getattr(self.structure, name)

    @property
    def exact(self) -> bool:
        """True when the structure can predict and take the strong step (the exact stepper)."""
        return bool(self.structure.exact)

    @property
    def profile(self) -> IrregularityProfile | None:
        """u(x), or None for the smooth rail."""
        return None if self.irregularity is None else self.irregularity.profile

    # ------------------------------------------------------------------ parts
    def deflection(self, position: ArrayLike, speed: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """(d̄ m, d̄̇ m/s): the structural part alone (the rail's deflection under the magnets)."""
        return self.structure.rail(position, speed)

    def offset(self, position: ArrayLike, speed: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """(ū m, v·dū/dx m/s): the irregularity part alone (zeros for the smooth rail)."""
        x = np.asarray(position, dtype=float).ravel()
        zero = np.zeros(x.shape)
        return with_irregularity(self.irregularity, x, speed, zero, zero.copy())

    # ------------------------------------------------------------------ the readout
    def rail(self, position: ArrayLike, speed: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """(r m, ṙ m/s) under magnets at ``position`` (m) moving at ``speed`` (m/s) now:
        deflection + irregularity, both footprint means, the rate with the transport terms."""
        r, rate = self.structure.rail(position, speed)
        if self.irregularity is None:
            return r, rate
        return with_irregularity(self.irregularity, np.asarray(position, dtype=float).ravel(), speed, r, rate)

    def predict(self, position: ArrayLike, speed: ArrayLike, force: ArrayLike) -> RailPrediction:
        """The structure's prediction of the coming step plus the irregularity at x_{k+1}
        (sensitivities unchanged). Raises ValueError when the stepper is not exact."""
        prediction = self.structure.predict(position, speed, force)
        if self.irregularity is None:
            return prediction
        r, rate = with_irregularity(self.irregularity, prediction.position, speed, prediction.deflection,
                                    prediction.rate)
        return replace(prediction, deflection=r, rate=rate)

    def step_strong(self, position: ArrayLike, speed: ArrayLike, force_start: ArrayLike,
                    force_end: ArrayLike) -> None:
        """The structure's strong step (the irregularity takes no part in the equations)."""
        self.structure.step_strong(position, speed, force_start, force_end)

    def readout_rows(self, position: ArrayLike, speed: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """The structure's rows (R, R'): r − ū = R w, ṙ − v·dū/dx = R' w."""
        return self.structure.readout_rows(position, speed)



def rail_under_magnets(params: GuidewayParameters, stepper: Stepper | LineStepper, magnet_length: float,
                       profile: IrregularityProfile | None = None) -> RailUnderMagnets:
    """The rail readout under magnets of footprint ``magnet_length`` (m) on the guideway of
    ``stepper``, with the irregularity of ``params`` (or ``profile``, if given).

    The structural part is the :class:`~.interface.InterfaceJacobian` of a segment's stepper, or
    the :class:`~.line.LineInterface` of a :class:`~.line.LineStepper` (a line of several spans,
    :func:`~.line.stepper_of_line`; positions from the start of span 1 either way).

    Raises:
        ValueError: ``magnet_length`` ≤ 0 (from :class:`~.interface.InterfaceJacobian`).
        ConfigError: a bad ``irregularity.*`` value.
    """
    structure = (LineInterface(stepper, magnet_length) if isinstance(stepper, LineStepper)
                 else InterfaceJacobian(stepper, magnet_length))
    return RailUnderMagnets(structure, magnet_irregularity(params, magnet_length, profile))


def irregularity_summary(params: GuidewayParameters, start: float = 0.0, end: float | None = None,
                         profile: IrregularityProfile | None = None) -> dict[str, Any]:
    """What a run's summary reports of the irregularity: ``type``, ``description``, and the
    ``rms_m`` and ``peak_m`` of u(x) sampled every irregularity.wavelength_min/8 over
    [``start``, ``end``] (m; default the span), with ``over_m`` = [start, end]. For
    ``type: none``: zeros."""
    profile = irregularity_profile(params) if profile is None else profile
    end = float(params.span_length) if end is None else float(end)
    start = float(start)
    if end < start:
        start, end = end, start
    out: dict[str, Any] = {"type": str(dict(params.irregularity)["irregularity.type"]),
                           "description": profile.describe(), "over_m": [start, end]}
    if profile.is_zero:
        out.update(rms_m=0.0, peak_m=0.0)
        return out
    dx = sample_spacing(params.irregularity_values())
    n = min(max(2, int(math.ceil((end - start) / dx)) + 1), 2_000_000)
    u = profile.value(np.linspace(start, end, n))
    out.update(rms_m=float(np.sqrt(np.mean(u * u))), peak_m=float(np.max(np.abs(u))))
    return out
