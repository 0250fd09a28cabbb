"""Fast readout of the rail under moving footprints (the magnets' gap sensors), for the real-time loop.

A levitation controller reads the rail deflection averaged over each magnet's footprint and its
rate, every step. The exact rows (:meth:`ModalGuideway.footprint_matrix` and
:meth:`~ModalGuideway.deflection_matrix`) evaluate the closed-form mode shapes: dozens of small
numpy calls per step. :class:`FootprintSeries` fits them once to one Chebyshev family, so that a
readout is one set of Chebyshev polynomials and one matrix product.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..recent import RecentResults
from .chebyshev import ChebyshevFamily, fit_chebyshev
from .structure import FloatArray, LinearGuideway, ModalGuideway


@dataclass(frozen=True)
class FootprintSeries:
    """Chebyshev series of the rail readout rows of one footprint length, fitted once to the
    model's exact rows.

    Φ(x)/l with Φ(x) = ∫₀ˣ z_rail (the rows of ``footprint_matrix("rail", 0, x)`` times x) and
    z_rail(x)/l (``deflection_matrix("rail", x)``), for the footprint length l, as one
    :class:`ChebyshevFamily` from the model's ``fit_chebyshev``: evaluating both at every
    footprint edge is then one set of Chebyshev polynomials and one matrix product, instead of
    the closed-form mode shapes' dozens of small numpy calls. Mode shapes are entire functions,
    so the series agree with the rows to rounding (checked at start-up to 1e-12 of their
    largest value).
    """

    span: float        #: m
    degree: int        #: Chebyshev terms N
    #: (3N, 2n): maps the state [q; q̇] to the coefficients of Φ·q/l, Φ·q̇/l and z·q/l.
    state_map: FloatArray

    @classmethod
    def fit(cls, guideway: LinearGuideway, length: float, tol: float = 1e-12) -> "FootprintSeries | None":
        """The series of a modal guideway for footprints of ``length`` (m), or None where they
        do not reproduce the rows to ``tol`` (the piecewise cubic rows of ``fe`` are not smooth
        and do not converge). The last few are kept, by the guideway object, length and tol
        (a sweep reads one guideway model in many runs; the fit costs ~5 ms)."""
        if not isinstance(guideway, ModalGuideway):
            return None
        return _SERIES.get((id(guideway), float(length), float(tol)), lambda: cls._fit(guideway, length, tol),
                           pins=(guideway,))

    @classmethod
    def _fit(cls, guideway: ModalGuideway, length: float, tol: float) -> "FootprintSeries | None":
        span, n = float(guideway.span_length), guideway.n_dof

        def rows(x: FloatArray) -> FloatArray:
            integral = guideway.footprint_matrix("rail", np.zeros_like(x), x) * x[:, None]
            return np.vstack([integral.T, guideway.deflection_matrix("rail", x).T])

        try:
            family: ChebyshevFamily = fit_chebyshev(rows, span)
        except RuntimeError:
            return None
        x = np.linspace(0.0, span, 97)
        exact = rows(x)
        if np.max(np.abs(family(x) - exact)) > tol * max(float(np.max(np.abs(exact))), 1e-300):
            return None
        c_integral, c_deflection = family.coefficients[:n].T / length, family.coefficients[n:].T / length
        state_map = np.zeros((3 * family.degree, 2 * n))
        state_map[: family.degree, :n] = c_integral
        state_map[family.degree: 2 * family.degree, n:] = c_integral
        state_map[2 * family.degree:, :n] = c_deflection
        return cls(span, family.degree, state_map)


#: The series FootprintSeries.fit keeps (None where the fit failed is kept as well).
_SERIES: RecentResults["FootprintSeries | None"] = RecentResults(4)
