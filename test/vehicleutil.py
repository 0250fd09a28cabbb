"""Vehicle parameters for the tests (the shipped EMS car with dotted overrides), and the rail
predictions of a coupled run for the strong-step tests."""
from __future__ import annotations

from pathlib import Path
from typing import Any

from maglev_guideway.config import nest, read_parameter_file
from maglev_guideway.model.interface import RailPrediction
from maglev_guideway.studies.coupled import CoupledRun
from maglev_guideway.vehicle import VehicleParams, params_from_dict

EMS_CONFIG = Path(__file__).resolve().parents[1] / "config" / "vehicle_ems.yaml"


def ems_params(**dotted: Any) -> VehicleParams:
    """The shipped EMS car (read as the node reads its file) with overrides given as
    ``ems__controller__ki=0.0`` (``__`` for the dots of the key)."""
    return vehicle_params(EMS_CONFIG, **dotted)


def vehicle_params(config: Path, **dotted: Any) -> VehicleParams:
    """A vehicle file (read as the node reads it) with overrides as :func:`ems_params` takes them."""
    tree = nest(read_parameter_file(config, "vehicle_node"))
    for key, value in dotted.items():
        node = tree
        parts = key.split("__")
        for p in parts[:-1]:
            node = node.setdefault(p, {})
        node[parts[-1]] = value
    return params_from_dict(tree)


def predictions_along(run: CoupledRun, at: tuple[int, ...]) -> list[RailPrediction]:
    """The guideway's rail predictions of ``run`` after each of the steps ``at`` (the run stepped
    to the last of them)."""
    out = []
    for k in range(max(at) + 1):
        run.step()
        if k in at:
            out.append(run.interface.predict(run.positions(), run.speeds, run.force))
    return out
