"""Options and error handling shared by the subcommands."""
from __future__ import annotations

import argparse
import functools
import json
import sys
from pathlib import Path
from typing import Any, Callable

from ..jsonsafe import finite_json
from ..model.parameters import ConfigError, GuidewayParameters, load_config

EXIT_USAGE = 2


def add_config_arguments(parser: argparse.ArgumentParser,
                         set_help: str = "override a configuration key, e.g. --set model.formulation=bridge_only "
                                         "(repeatable)",
                         config_help: str = "parameter YAML (guideway_node: ros__parameters: ...); default: the "
                                            "shipped config/guideway.yaml (the paper's case)") -> None:
    """--config F (a ROS parameter YAML) and repeated --set key=value."""
    parser.add_argument("--config", type=Path, default=None, help=config_help)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help=set_help)


def parameters_from(args: argparse.Namespace) -> GuidewayParameters:
    """The validated parameters of --config and --set."""
    return load_config(args.config, args.set)


def fail(message: str, command: str | None = None, code: int = EXIT_USAGE) -> int:
    """Print a one-line error (``maglev-guideway [command]: error: ...``) and return ``code``."""
    text = " ".join(str(message).split())
    prefix = f"maglev-guideway {command}" if command else "maglev-guideway"
    print(f"{prefix}: error: {text}", file=sys.stderr)
    return code


def reports_config_errors(run: Callable[[argparse.Namespace], int]) -> Callable[[argparse.Namespace], int]:
    """Turn ConfigError (and unreadable files) into a one-line message and exit status 2."""
    @functools.wraps(run)
    def wrapper(args: argparse.Namespace) -> int:
        try:
            return run(args)
        except ConfigError as exc:
            return fail(str(exc))
    return wrapper


def print_json(payload: Any) -> None:
    """Print one line of JSON (NaN becomes null)."""
    print(json.dumps(finite_json(payload)))
