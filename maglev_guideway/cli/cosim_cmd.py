"""``maglev-guideway cosim``: run ``guideway_node`` and ``vehicle_node`` as processes over DDS.

Both nodes start with loopback-only discovery and a domain id leased for this run
(:mod:`maglev_guideway.nodes.procs`), in lockstep. The vehicle runs until its reference passes
``end_position`` plus the guideway's ``simulate.free_vibration_time`` (so that the open-loop
paper case covers exactly the steps of ``maglev-guideway simulate``), then exits; the guideway
is stopped with SIGINT and both write a JSON summary, which this command prints. With
``--record DIR`` the guideway records its topics to the MCAP bag ``DIR``; with ``--out DIR`` a
PNG of the midspan deflections (read from the bag) is written to ``DIR``.

Several ``--vehicle-config`` files: one ``vehicle_node`` per file, each in its own namespace (the
file's name, made unique), the guideway told about them (its ``vehicles`` parameter, see
:mod:`maglev_guideway.nodes.fleet`); the run ends when every vehicle has ended its run, and the
summary lists each vehicle's exit and status under ``vehicles``.
"""
from __future__ import annotations

import argparse
import json
import math
import re
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from ..model.parameters import MODEL_KEY_SPECS, ConfigError, default_config_path, load_config
from ..nodes.guideway_params import NODE_PARAMS as GUIDEWAY_NODE_PARAMS
from ..nodes.vehicle_params import NODE_PARAMS as VEHICLE_NODE_PARAMS
from ..vehicle.params import vehicle_specs
from .common import fail, print_json
from .vehicle_sim import add_vehicle_arguments

DEFAULT_VEHICLE_CONFIG = "vehicle.yaml"


def _config_dir() -> Path:
    return default_config_path().parent


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``cosim`` subcommand."""
    p = subparsers.add_parser(
        "cosim", help="co-simulation: guideway_node + vehicle_node as processes over DDS (lockstep)",
        description="Start guideway_node and vehicle_node (loopback DDS, a leased domain id), run the "
                    "vehicle over the span in lockstep and print a summary.")
    p.add_argument("--config", type=Path, default=None,
                   help="guideway parameter YAML (default: the shipped config/guideway.yaml)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a guideway key (model or guideway_node's own), e.g. --set integrator.dt=0.0005 "
                        "(repeatable; passed to guideway_node as -p KEY:=VALUE)")
    add_vehicle_arguments(p, coupling=False, several=True,
                          config_help="vehicle parameter YAML (default: config/vehicle.yaml, the paper's open-loop "
                                      "patch; config/vehicle_ems.yaml for the EMS car). Repeat it for several "
                                      "vehicles on the guideway: one vehicle_node per file, each in its own "
                                      "namespace (the file's name). --vehicle-set values go to every vehicle_node "
                                      "as -p KEY:=VALUE")
    p.add_argument("--record", type=Path, default=None, metavar="DIR",
                   help="record the guideway's topics to this MCAP rosbag2 folder")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="write midspan.png (midspan deflections) and summary.json here")
    p.add_argument("--json", action="store_true", help="print the summary as one line of JSON")
    p.add_argument("--timeout", type=float, default=300.0, help="give up after this many seconds (default 300)")
    p.add_argument("--domain-id", type=int, default=None, help="ROS domain id (default: a free one)")
    p.add_argument("--keep-logs", type=Path, default=None, metavar="DIR",
                   help="keep the nodes' logs in this folder")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the co-simulation; 0 when both nodes ended cleanly and the run is ok."""
    from ..nodes import procs
    from ..vehicle import VehicleConfigError, VehicleModel
    from .vehicle_sim import load_vehicle

    config = Path(args.config) if args.config else default_config_path()
    vconfigs = [Path(v) for v in args.vehicle_config] if args.vehicle_config else \
        [_config_dir() / DEFAULT_VEHICLE_CONFIG]
    try:
        model_sets = _model_sets(args.set)  # node keys are checked there and go to guideway_node as they are
        params = load_config(config, model_sets)
        vehicles = []
        for vconfig in vconfigs:
            vparams = load_vehicle(vconfig, args.vehicle_set)
            vehicle = VehicleModel(vparams)
            # the controller's own dt rule for the coupling vehicle_node will use (the file's or
            # --vehicle-set's `coupling`, both in vparams.extra)
            coupling = vehicle.coupling(str(vparams.extra.get("coupling", "auto")))
            vehicle.check_dt(params.dt, coupling)
            vehicles.append((vconfig, vparams, coupling))
    except (ConfigError, VehicleConfigError, OSError) as exc:
        return fail(str(exc))
    lengths = {vp.magnets.length for _, vp, _ in vehicles}
    if len(lengths) > 1:
        return fail("magnets.length: the vehicles' footprints differ ("
                    + ", ".join(f"{c}: {vp.magnets.length:g} m" for c, vp, _ in vehicles)
                    + "); allowed: one footprint length for every vehicle on the guideway (its load.length)")
    vparams = vehicles[0][1]
    namespaces = _namespaces([c for c, _, _ in vehicles])
    record = args.record
    if record is not None:
        from ..bag import RecordPathError, check_writable

        try:
            check_writable(record)  # before anything starts: exit 2, the path named
        except RecordPathError as exc:
            return fail(str(exc), "cosim")
    work = Path(tempfile.mkdtemp(prefix="maglev_cosim_"))
    if record is None and args.out is not None:
        record = work / "bag"
    logs = Path(args.keep_logs) if args.keep_logs else work
    logs.mkdir(parents=True, exist_ok=True)
    gw_summary = work / "guideway.json"
    veh_summaries = [work / f"vehicle{'_' + ns if ns else ''}.json" for ns in namespaces]

    gw_args = ["--params-file", str(config), "-p", f"summary_path:={gw_summary}"]
    gw_specs = {**MODEL_KEY_SPECS, **{p.name: p for p in GUIDEWAY_NODE_PARAMS}}
    for item in args.set:
        gw_args += ["-p", _ros_override(item, gw_specs)]
    if abs(vparams.magnets.length - params.load.length) > 1e-12:
        gw_args += ["-p", f"load.length:={vparams.magnets.length!r}"]
    if record is not None:
        gw_args += ["-p", f"record.path:={record}"]
    profile_file = str(dict(params.irregularity).get("irregularity.file", "") or "")
    if profile_file:   # resolved against the parameter file's folder (the node would take its working directory)
        gw_args += ["-p", f"irregularity.file:={profile_file}"]
    if len(vehicles) > 1:
        gw_args += ["-p", f"vehicles:=[{', '.join(namespaces)}]"]
    for _, vp, coupling in vehicles:
        if coupling == "strong" and params.integrator != "exact":
            return fail(f"integrator.method: invalid value {params.integrator!r} with the strong coupling of "
                        f"{vp.controller}; allowed: exact (or --vehicle-set coupling=explicit)")
    veh_specs = {**{p.key: p for p in vehicle_specs()}, **{p.name: p for p in VEHICLE_NODE_PARAMS}}
    veh_commands = []
    for (vconfig, _, _), ns, veh_summary in zip(vehicles, namespaces, veh_summaries):
        veh_args = ["--params-file", str(vconfig), "-p", f"summary_path:={veh_summary}",
                    "-p", f"after_end_s:={float(params.free_vibration_time)!r}"]
        if ns:   # its own namespace; the guideway's parameters by its absolute name; say when it has left
            veh_args += ["-r", f"__ns:=/{ns}", "-p", "guideway_node:=/guideway_node", "-p", "announce_end:=true"]
        for item in args.vehicle_set:
            veh_args += ["-p", _ros_override(item, veh_specs)]
        veh_commands.append((procs.node_command("vehicle_node", veh_args),
                             logs / f"vehicle_node{'_' + ns if ns else ''}.log"))

    lease = procs.allocate_domain_id(args.domain_id)
    env = procs.ros_env(lease.domain_id)
    wall0 = time.monotonic()
    guideway = procs.start(procs.node_command("guideway_node", gw_args), env, logs / "guideway_node.log")
    nodes = [procs.start(command, env, log) for command, log in veh_commands]
    try:
        vehicle_rcs = _wait_for_the_run(nodes, guideway, args.timeout)
        if any(rc is None for rc in vehicle_rcs) and guideway.poll() is None:
            print(f"maglev-guideway: error: the run did not end within --timeout {args.timeout:g} s "
                  f"(logs: {logs})", file=sys.stderr)
        for i, (node, rc) in enumerate(zip(nodes, vehicle_rcs)):
            if rc is None:
                rc = procs.stop(node) if node.poll() is None else int(node.wait())
                vehicle_rcs[i] = rc if rc != 0 else -1  # it had not finished by itself
    finally:
        guideway_rc = procs.stop(guideway)
        for node in nodes:
            if node.poll() is None:
                procs.stop(node)
        lease.release()
    wall = time.monotonic() - wall0
    try:
        gw = json.loads(gw_summary.read_text())
        vehs = [json.loads(path.read_text()) for path in veh_summaries]
    except (OSError, ValueError) as exc:
        print(f"maglev-guideway: error: no summary from the nodes ({exc}); logs: {logs}", file=sys.stderr)
        return 1
    summary = _summary(gw, vehs[0], params.span_length, wall, vehicle_rcs[0], guideway_rc, args.record)
    if len(vehicles) > 1:
        summary["vehicles"] = [_vehicle_summary(ns, str(c), veh, rc)
                               for (c, _, _), ns, veh, rc in zip(vehicles, namespaces, vehs, vehicle_rcs)]
        summary["vehicle_exit"] = next((rc for rc in vehicle_rcs if rc != 0), 0)
        summary["error"] = gw.get("error") or next((v.get("error") for v in vehs if v.get("error")), None)
        for key in ("controller", "coupling", "max_gap_deviation_m", "min_gap_m", "max_gap_m", "nominal_gap_m",
                    "gap_limits_m", "status_ok", "status"):
            summary.pop(key, None)   # per vehicle, in "vehicles"
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "summary.json").write_text(json.dumps(summary, indent=1))
        if record is not None and summary.get("recording_ok", True):
            summary["plot"] = str(_plot(record, args.out / "midspan.png"))
    if args.json:
        print_json(summary)
    else:
        _print(summary)
    if summary["error"]:
        print(f"maglev-guideway: error: {summary['error']}", file=sys.stderr)
    if summary.get("recording_ok") is False:
        print(f"maglev-guideway: error: {summary['recording_error']}", file=sys.stderr)
    ok = (all(rc == 0 for rc in vehicle_rcs) and guideway_rc == 0 and not summary["error"]
          and all(v.get("finished", False) and v.get("status_ok", True) is not False for v in vehs)
          and summary.get("recording_ok") is not False)
    if ok:
        shutil.rmtree(work, ignore_errors=True)  # summaries, and logs unless --keep-logs
    else:
        print(f"maglev-guideway: the nodes' logs are in {logs}", file=sys.stderr)
    return 0 if ok else 1


def _ros_override(item: str, specs: dict[str, Any]) -> str:
    """``KEY=VALUE`` as a ROS ``-p KEY:=VALUE`` of the key's declared type: ``speed=0`` becomes
    ``speed:=0.0`` (ROS parameters are typed: an integer does not set a double)."""
    from ..config.yaml12 import parse_value

    key, _, raw = item.partition("=")
    key, value = key.strip(), parse_value(raw.strip())
    spec = specs.get(key)
    kind = getattr(spec, "kind", None)

    def render(v: Any, k: Any) -> str:
        if k is float and isinstance(v, (int, float)) and not isinstance(v, bool):
            return repr(float(v))
        if isinstance(v, bool):
            return "true" if v else "false"
        return str(v)
    if isinstance(value, (list, tuple)):
        element = getattr(kind, "__args__", (None,))[0]
        return f"{key}:=[{', '.join(render(v, element) for v in value)}]"
    return f"{key}:={render(value, kind)}"


def _model_sets(items: list[str]) -> list[str]:
    """The ``--set`` items of model keys (checked by the model's loader); those of guideway_node's
    own keys are checked here by their specs. All go to the node as ``-p KEY:=VALUE``.

    Raises:
        ConfigError: an unknown key or a bad node value (named).
    """
    from ..config.yaml12 import parse_value
    from ..model.parameters import MODEL_KEY_SPECS
    from ..nodes.guideway_params import NODE_PARAMS

    node_specs = {p.name: p for p in NODE_PARAMS}
    model = []
    for item in items:
        key, _, value = item.partition("=")
        spec = node_specs.get(key.strip())
        if spec is None or key.strip() in MODEL_KEY_SPECS:
            model.append(item)
            continue
        reason = spec.check(parse_value(value.strip()))
        if reason:
            raise ConfigError(reason)
    return model


def _namespaces(configs: list[Path]) -> list[str]:
    """One vehicle: '' (the guideway's own topics). Several: a namespace each, from the file's
    name (letters, digits, underscores), with _2, _3, ... for a name given again."""
    if len(configs) == 1:
        return [""]
    names: list[str] = []
    for path in configs:
        base = re.sub(r"\W", "_", path.stem) or "vehicle"
        base = base if not base[0].isdigit() else f"v_{base}"
        name, n = base, 1
        while name in names:
            n += 1
            name = f"{base}_{n}"
        names.append(name)
    return names


def _wait_for_the_run(vehicles: list[Any], guideway: Any, timeout: float) -> list[int | None]:
    """Each vehicle's exit status once it ends its run (None where it had not: the guideway
    ended first, an error, since it ends the run itself only on a failure such as
    ``lockstep.max_rejections``, or the timeout passed). Polls them all, so a failed guideway
    does not leave us waiting for the timeout."""
    deadline = time.monotonic() + timeout
    rcs: list[int | None] = [None] * len(vehicles)
    while time.monotonic() < deadline:
        for i, vehicle in enumerate(vehicles):
            if rcs[i] is None:
                rc = vehicle.poll()
                rcs[i] = None if rc is None else int(rc)
        if all(rc is not None for rc in rcs) or guideway.poll() is not None:
            return rcs
        time.sleep(0.05)
    return rcs


def _vehicle_summary(namespace: str, config: str, veh: dict[str, Any], rc: int | None) -> dict[str, Any]:
    """One vehicle's entry in the summary of several."""
    out = {"namespace": namespace, "config": config, "exit": rc, "finished": veh.get("finished"),
           "controller": veh.get("controller"), "coupling": veh.get("coupling"), "error": veh.get("error")}
    for k in ("status_ok", "status", "max_gap_deviation_m", "min_gap_m", "max_gap_m"):
        if k in veh:
            out[k] = veh[k]
    return out


def _summary(gw: dict[str, Any], veh: dict[str, Any], span: float, wall: float, vehicle_rc: int,
             guideway_rc: int, record: Path | None) -> dict[str, Any]:
    out: dict[str, Any] = {
        "controller": veh.get("controller"), "steps": gw.get("steps"), "sim_time_s": gw.get("sim_time_s"),
        "wall_time_s": wall, "stepping_wall_time_s": gw.get("wall_time_s"), "steps_per_s": gw.get("steps_per_s"),
        "real_time_factor": gw.get("real_time_factor"), "rejected": gw.get("rejected"),
        "stale_dropped": gw.get("stale_dropped"), "vehicle_exit": vehicle_rc, "guideway_exit": guideway_rc,
        "error": gw.get("error") or veh.get("error"), "coupling": veh.get("coupling"),
        # lockstep.horizon: the steps taken from load plans (several a message), and how many plans;
        # the rail predictions published (a forecasting vehicle does not read them: it unsubscribes)
        "plan_steps": gw.get("plan_steps"), "plans": gw.get("plans"), "predictions": gw.get("predictions"),
    }
    for name, peak in sorted(gw.get("probe_peaks", {}).items()):
        key = name.replace("@", "_at_")
        out[f"{key}_peak_m"] = peak["max_m"]
        out[f"{key}_peak_time_s"] = peak["max_at_s"]
    if veh.get("controller") == "ems":
        for k in ("max_gap_deviation_m", "min_gap_m", "max_gap_m", "nominal_gap_m", "gap_limits_m", "status_ok",
                  "status"):
            out[k] = veh.get(k)
    if record is not None:
        out["bag"] = str(record)
    if "recording_ok" in gw:  # the guideway recorded (to --record, or for --out's plot)
        out["recording_ok"] = gw["recording_ok"]
        out["recording_error"] = gw.get("recording_error")
    return out


def _print(summary: dict[str, Any]) -> None:
    def fmt(v: Any) -> str:
        if isinstance(v, float):
            return f"{v:.6g}" if math.isfinite(v) else "nan"
        return str(v)
    print("co-simulation (guideway_node + vehicle_node, lockstep over DDS)")
    for key, value in summary.items():
        print(f"  {key:28s} {fmt(value)}")


def _plot(bag: Path, png: Path) -> Path:
    from .. import topics
    from ..bag import load
    from ..plotting import new_figure, save

    data = load(bag)
    probes = data[topics.find_in(data, topics.PROBES)]
    fig, ax = new_figure(figsize=(8, 4.5))
    for j, name in enumerate(probes.names):
        ax.plot(probes.t, probes.position[:, j] * 1e3, label=name)
    ax.set_xlabel("sim time (s)")
    ax.set_ylabel("deflection (mm, downward +)")
    ax.invert_yaxis()
    ax.grid(True, alpha=0.3)
    ax.legend()
    ax.set_title("midspan deflections, guideway_node + vehicle_node (lockstep)")
    return save(fig, png, dpi=110, tight_layout=True)


def main(argv: list[str] | None = None) -> int:
    """``python -m maglev_guideway.cli.cosim_cmd`` (same options as ``maglev-guideway cosim``)."""
    parser = argparse.ArgumentParser(prog="maglev-guideway")
    register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["cosim", *(sys.argv[1:] if argv is None else argv)])
    return int(args.func(args))


if __name__ == "__main__":
    sys.exit(main())
