"""The vehicle node's own parameters (beside the vehicle model's keys in its parameter file), ROS-free.

Each with its unit, range and whether it may change at run time (``wait_warn_s`` only; the
others, and every vehicle model key, are read-only). The vehicle model's keys come from the
field metadata of :class:`maglev_guideway.vehicle.VehicleParams`.
"""
from __future__ import annotations

from ..config import ParamSpec
from .schedule import THREAD_PRIORITY

#: A node parameter from its default: the package's one spec type.
NodeParam = ParamSpec.of

COUPLINGS: tuple[str, ...] = ("auto", "strong", "explicit")

#: The node's own parameters (the vehicle model's come from VehicleParams).
NODE_PARAMS: tuple[NodeParam, ...] = (
    NodeParam("mode", "lockstep", "", "lockstep: answer each guideway request on sim time; realtime: "
              "own steady-clock schedule at dt", choices=("lockstep", "realtime")),
    NodeParam("executor", "events", "", "rclpy executor: events or single", choices=("events", "single")),
    NodeParam("dt", 0.001, "s", "realtime: control period (lockstep takes dt from the request stamps)",
              1e-5, 1.0),
    NodeParam("coupling", "auto", "", "coupling: strong (lockstep: answer the guideway's rail prediction "
              "with the end-of-step loads; realtime: run lead_steps ahead on the guideway's rail forecast; "
              "both stable at the controller's rate), explicit (loads from the latest rail, held over the "
              "step), auto (strong where the forces depend on the rail, e.g. ems)", choices=COUPLINGS),
    THREAD_PRIORITY,
    NodeParam("lead_steps", 2, "", "realtime, strong coupling: steps L the loads are computed ahead of the "
              "guideway (at least the loads' transport delay in steps; the guideway's "
              "realtime.forecast_horizon must be >= L + the rail's delay + 1)", 0, 15),
    NodeParam("after_end_s", 0.0, "s", "sim time to keep running after the reference passed "
              "end_position (the load is then off the span; lets the guideway ring out)", 0.0, 1e4),
    NodeParam("announce_end", False, "", "lockstep: when the run is over, answer the request with one empty "
              "vehicle/magnet_loads (no magnets): a guideway shared by several vehicles then stops waiting for "
              "this one (cosim sets it when it starts several vehicles)"),
    NodeParam("wait_warn_s", 2.0, "s", "warn (throttled) after this long without a request", 0.01, 3600.0,
              runtime=True),
    NodeParam("start_timeout_s", 30.0, "s", "realtime: exit with an error if no guideway/rail_at_magnets "
              "arrives within this long of the start", 0.1, 3600.0),
    NodeParam("guideway_node", "guideway_node", "", "name of the guideway node, to check that its "
              "load.length equals magnets.length and that it runs in the same mode ('' = no check)"),
    NodeParam("summary_path", "", "", "write a JSON summary (steps, gaps) here at exit ('' = off)"),
)
