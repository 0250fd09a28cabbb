"""The EMS vehicle's integration: compiled where the C extension was built, Python otherwise.

``_ems_kernels.c`` (built by ``pip install`` / ``colcon build`` through setup.py, optional) is the
compiled twin of the methods of :class:`~maglev_guideway.vehicle.ems.EmsDynamics` on the hot
path of the coupled step: :meth:`~.EmsDynamics.integrate` (RK4 with substeps against a rail at
constant rate), :meth:`~.EmsDynamics.integrate_ramp` (against a rail held linearly over the
step), :meth:`~.EmsDynamics.rail_force_list` and :meth:`~.EmsDynamics.outputs` (read by the
vehicle node every step); and of the whole strong coupling step,
:func:`~maglev_guideway.vehicle.strong.solve_strong_step` (``strong_solve``: the Newton iteration
with its ~2 ramp integrations per step and the 2n more of each rebuild of the sensitivities, in
one call; ``train_strong_solve`` the same for a train of C cars; their one core ``strong_core`` on
C arrays also serves the monolithic run's compiled loop, :mod:`maglev_guideway.studies.compiled_run`).
The Python loops stay the reference: the C code does the same floating-point operations in the
same order (no FMA contraction, ``-ffp-contract=off``), so the integrations and
outputs give the same doubles; the Newton solve's small matrix products and its LU solve differ
from numpy's by rounding. The tests compare them.
Why C: one integration of the shipped car (10 magnets, 2 substeps, 8 right-hand sides) costs
≈ 200 µs as a Python loop and ≈ 6 µs compiled (≈ 2 µs of arithmetic, the rest converting the
Python lists in and out; ``bench/model_step.py``); numpy cannot help (≈ 75 µs per right-hand
side for n = 10, all call overhead, see ems.py), and numba's JIT compile would sit in every
``simulate`` and node start (the reasons of :mod:`maglev_guideway.model.kernels`).

Why a separate extension and not entry points in ``model/_kernels.c``: the vehicle package does
not depend on the guideway model (the vehicle node runs without it), and the two C files share
no code beyond a few lines of buffer handling.

``MAGLEV_GUIDEWAY_KERNELS=numpy`` in the environment forces the Python twins, as it does the
model's numpy twins. :data:`compiled` is the extension module, or None.
"""
from __future__ import annotations

from types import ModuleType

from ..extensions import load_compiled




#: The compiled extension, or None where it is not built (or disabled by the environment).
compiled: ModuleType | None = load_compiled("maglev_guideway.vehicle._ems_kernels")

#: Order of the scalar parameters in the packed array the extension reads (then the n magnet
#: arms); must match the P_* enum of _ems_kernels.c.
PARAMETER_ORDER: tuple[str, ...] = (
    "n", "c0", "kp", "kd", "ki", "F_ff", "inv_ktot", "i_max", "wc", "R", "two_k", "u_max", "Ktot",
    "F_sat", "coil_model", "ks", "cs", "g", "inv_m", "c_land", "k_contact", "d_contact", "P", "Mb", "Ib",
    "pitch", "eta_max",
)
