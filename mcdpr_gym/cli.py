"""The ``mcdpr`` command line.

Each layer contributes its sub-commands through an ``add_commands(subparsers)`` function in its
own ``cli`` module (``mcdpr_gym.cli``, then ``planners.cli`` and ``agents.cli`` when installed);
this module only discovers them by name, so the model never imports the planners.

Errors in user input (:class:`UserError`) exit with code 2 and one line on stderr, no
traceback. A command checks its input inside :func:`user_input`, which makes every
``ValueError`` raised there (a flag, a file, a preset) a :class:`UserError`; a ``ValueError``
from the work that follows is a bug and shows as one (a traceback, exit 1).
"""

from __future__ import annotations

import argparse
import contextlib
import errno
import importlib
import math
import sys
from collections.abc import Callable, Iterator, Sequence
from typing import Any, NoReturn

import numpy as np

from mcdpr_gym.config import PRESETS

COMMAND_MODULES = ("mcdpr_gym.cli", "planners.cli", "agents.cli")

PARAM_UNITS = {
    "L_m": "m", "r_m": "m", "beta_max_deg": "deg", "L_c": "m", "l_min": "m", "l_max": "m",
    "t_min": "N", "t_max": "N", "exit_heights": "m", "ee_size": "m", "ee_mass": "kg",
    "ee_anchors": "m", "base_mass": "kg", "com_offset": "m", "wheel_contacts": "m",
    "gravity": "m/s²", "eta": "m", "r_c": "m", "r_gc": "m", "dt": "s", "goal_bias": "-",
    "grid_step": "m", "tip_margin": "N·m", "clearance": "m", "edge_room": "m",
    "partial_steps": "-", "restart_after": "iterations", "wheel_radius": "m",
    "column_radius": "m",
    "max_base_speed": "m/s", "max_base_accel": "m/s²", "max_turn_rate": "rad/s",
    "max_turn_accel": "rad/s²", "max_wheel_speed": "rad/s", "max_ee_speed": "m/s",
    "max_ee_accel": "m/s²", "max_cable_speed": "m/s", "max_wheel_accel": "rad/s²",
}

PRESET_HELP = f"parameter preset, one of {', '.join(PRESETS)}"  # the --preset flags' help


# write errors that say where the output goes, not what the program does (exit 2, one line)
WRITE_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EFBIG})


class UserError(ValueError):
    """A problem with what the user typed or gave (exit code 2)."""


@contextlib.contextmanager
def user_input() -> Iterator[None]:
    """Checks of the user's input: a ``ValueError`` raised in the block becomes a
    :class:`UserError` (exit 2, one line)."""
    try:
        yield
    except UserError:
        raise
    except ValueError as exc:
        raise UserError(str(exc)) from None


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # one line, exit 2 (argparse prints usage too)
        self.exit(2, f"{self.prog}: error: {message}\n")


class DefaultsHelpFormatter(argparse.HelpFormatter):
    """argparse's help with "(default: X)" added to a flag that does not give its default
    itself and has one to show (not None, not False, not an empty list, not a required
    flag's)."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        if ("default" in text or action.required or action.default is None
                or action.default is False or action.default is argparse.SUPPRESS
                or action.default == []):  # a repeatable flag given no times
            return text
        return text + " (default: %(default)s)"


def script_parser(doc: str | None, **kwargs: Any) -> argparse.ArgumentParser:
    """The argument parser of a script under ``scripts/`` (``kwargs``: those of
    ``ArgumentParser``): its description is the first paragraph of the script's docstring
    ``doc``; a bad flag is one line on stderr, ``"<script>: error: argument --flag: ..."``, and
    exit code 2 (argparse's usage is left out, as in ``mcdpr``)."""
    first = (doc or "").strip().split("\n\n")[0]
    kwargs.setdefault("formatter_class", DefaultsHelpFormatter)
    return _Parser(description=" ".join(first.split()), **kwargs)


def int_at_least(lo: int) -> Callable[[str], int]:
    """An argparse ``type``: an integer ≥ ``lo`` (a count, a seed); anything else is the flag's
    one-line error."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = lo - 1
        if value < lo:
            raise argparse.ArgumentTypeError(f"{text!r}: expected an integer ≥ {lo}")
        return value

    return parse


def numbers_of(item: Callable[[str], Any]) -> Callable[[str], list[Any]]:
    """An argparse ``type``: a comma-separated list ``"120,60"``, at least one, each checked by
    the ``type`` ``item`` (:func:`int_at_least`, :func:`float_in`)."""
    def parse(text: str) -> list[Any]:
        parts = [p.strip() for p in text.split(",") if p.strip()]
        if not parts:
            raise argparse.ArgumentTypeError(f"{text!r}: expected a comma-separated list")
        return [item(p) for p in parts]

    return parse


def float_in(lo: float, hi: float = math.inf, lo_open: bool = False) -> Callable[[str], float]:
    """An argparse ``type``: a finite number in ``[lo, hi]`` (``(lo, hi]`` with ``lo_open``), in
    the flag's unit; anything else is the flag's one-line error."""
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if not (math.isfinite(value) and (value > lo if lo_open else value >= lo) and value <= hi):
            if math.isfinite(hi):
                where = f"in {'(' if lo_open else '['}{lo:g}, {hi:g}]"
            else:
                where = f"> {lo:g}" if lo_open else f"≥ {lo:g}"
            raise argparse.ArgumentTypeError(f"{text!r}: expected a number {where}")
        return value

    return parse


def check_seed(value: int, flag: str = "--seed") -> int:
    """``value`` if it is an integer in [0, 2^64 - 1] (what a scenario or plan file keeps, the
    same bound for every command); :class:`UserError` naming ``flag`` otherwise."""
    from mcdpr_gym.scenario import MAX_SEED

    if not 0 <= value <= MAX_SEED:
        raise UserError(f"{flag} = {value}: expected an integer in [0, 2^64 - 1]")
    return int(value)


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_fmt(v) for v in value) + "]"
    return str(value)


def cmd_info(args: argparse.Namespace) -> int:
    """Print the robot, one scenario of the preset and γ and the margins at its start."""
    from mcdpr_gym.config import get_preset
    from mcdpr_gym.model.constraints import CONSTRAINTS, state_margins
    from mcdpr_gym.model.indices import cable_state, performance
    from mcdpr_gym.model.statics import tension_distribution
    from mcdpr_gym.scenario import scenario_from_seed

    with user_input():
        preset = get_preset(args.preset)
        scn = scenario_from_seed(check_seed(args.seed), preset)
    print(f"mcdpr-gym preset '{preset.name}': 4 differential-drive bases, 8 cables, "
          "translational end-effector")
    print("\nparameters (docs/model.md explains each):")
    params = preset.to_params()
    width = max(map(len, params))  # max_wheel_speed: one column for every value
    for key, value in params.items():
        if key == "ee_anchors":
            value = f"cube corners, ±{preset.robot.ee_size / 2:g}"
        print(f"  {key:<{width}} {_fmt(value):<34} [{PARAM_UNITS[key]}]")
    print(f"\nscenario (seed {args.seed}): arena {_fmt(scn.arena.tolist())} m, "
          f"{len(scn.obstacles)} obstacles, target obstacle {scn.target_obstacle}")
    for q, ob in enumerate(scn.obstacles):
        tag = "  <- target" if q == scn.target_obstacle else ""
        print(f"  obstacle {q}: x {ob[0]:6.3f}  y {ob[1]:6.3f}  r {ob[2]:g}  h {ob[3]:g}{tag}")
    for j in range(4):
        (x, y, th), (gx, gy) = scn.bases_start[j], scn.bases_goal[j]
        print(f"  base {j}: start ({x:6.3f}, {y:6.3f}, θ {np.degrees(th):7.2f}°) "
              f"-> goal ({gx:6.3f}, {gy:6.3f})")
    print(f"  end-effector: start {_fmt(np.round(scn.ee_start, 3).tolist())} -> goal "
          f"{_fmt(np.round(scn.ee_goal, 3).tolist()) if scn.ee_goal is not None else 'free'}")
    gk, gs, g = performance(scn.bases_start, scn.ee_start, preset.robot)
    cs = cable_state(scn.bases_start, scn.ee_start, preset.robot)
    td = tension_distribution(cs.u, cs.c0, cs.C, preset.robot)
    print(f"\nat the start state: γ_k = {gk:.3f}, γ_s = {gs:.3f}, γ = γ_k + γ_s = {g:.3f}")
    print(f"  tensions [N] ({td.method}): {_fmt(np.round(td.tensions, 2).tolist())}")
    print(f"  cable lengths [m]: {_fmt(np.round(cs.length, 3).tolist())}")
    margins = state_margins(scn.bases_start, scn.ee_start, preset.robot, preset.constraints,
                            scn.obstacles, scn.arena)
    print("  smallest margin per constraint (positive = satisfied):")
    for name, m in margins.items():
        info = CONSTRAINTS[name]
        print(f"    eq. {info.eq:<2} {name:<16} {float(np.min(m)):8.3f} {info.unit:<3} "
              f"{info.text}")
    return 0


def cmd_scenario(args: argparse.Namespace) -> int:
    """Write a generated scenario, or check a scenario file."""
    from mcdpr_gym.io import check_output_file
    from mcdpr_gym.scenario import load_scenario, save_scenario, scenario_from_seed

    with user_input():
        if args.check:
            given = [flag for flag, value in (("--out", args.out), ("--seed", args.seed),
                                              ("--preset", args.preset)) if value is not None]
            if given:
                raise UserError(f"--check FILE only reads a file; {', '.join(given)} "
                                "would be ignored (write a scenario without --check)")
            scn = load_scenario(args.check)
            n = len(scn.obstacles)
            print(f"{args.check}: valid scenario ({n} obstacle{'' if n == 1 else 's'})")
            return 0
        if not args.out:
            raise UserError("scenario: give --out FILE to write a scenario, or --check FILE")
        check_output_file(args.out, "--out")
        seed = 0 if args.seed is None else args.seed
        preset = "paper" if args.preset is None else args.preset
        scn = scenario_from_seed(check_seed(seed), preset)
    save_scenario(args.out, scn)
    print(f"wrote {args.out} (preset {preset}, seed {seed})")
    return 0


def add_commands(sub: Any) -> None:
    """The model layer's commands: ``info`` and ``scenario``."""
    p = sub.add_parser("info", help="print the robot, a scenario and γ at its start",
                       description=cmd_info.__doc__)
    p.add_argument("--preset", default="paper", help=f"{PRESET_HELP} (default: paper)")
    p.add_argument("--seed", type=int, default=0, help="scenario seed (default: 0)")
    p.set_defaults(func=cmd_info)
    p = sub.add_parser("scenario", help="write a generated scenario or check a scenario file",
                       description="Write the paper-style scenario of a seed as mcdpr-scenario/1 "
                       "JSON, or check a scenario file (exit 2 with the first problem).")
    p.add_argument("--seed", type=int, help="scenario seed (default: 0)")
    p.add_argument("--preset", help=f"{PRESET_HELP} (default: paper)")
    p.add_argument("--out", help="output file (JSON)")
    p.add_argument("--check", metavar="FILE",
                   help="validate this scenario file instead (with none of the other options)")
    p.set_defaults(func=cmd_scenario)


def build_parser() -> argparse.ArgumentParser:
    """The full parser, with the commands of every installed layer."""
    parser = _Parser(prog="mcdpr", description="Planning and simulation for mobile cable-driven "
                     "parallel robots (Xu, Kim, Park 2022). Run 'mcdpr COMMAND --help'.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name == name:
                continue
            raise
        if hasattr(module, "add_commands"):
            module.add_commands(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``mcdpr`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args))
    except UserError as exc:  # bad user input: one line, no traceback
        print(f"mcdpr {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"mcdpr {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader of stdout left (mcdpr plan | head): stop quietly
        _silence_stdout()
        return 1
    except OSError as exc:  # the output's disk is full or read-only: the place the user gave
        if exc.errno not in WRITE_ERRNOS:
            raise
        where = f" {exc.filename}" if exc.filename else " the output"
        print(f"mcdpr {args.command}: error: cannot write{where}: {exc.strerror}",
              file=sys.stderr)
        return 2


def _silence_stdout() -> None:
    """Point stdout at the null device, so that the interpreter's final flush of a closed pipe
    raises nothing (the Python docs' recipe for SIGPIPE, "Note on SIGPIPE")."""
    import os

    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())


if __name__ == "__main__":  # python -m: the module's own classes, not this copy's (UserError)
    from mcdpr_gym.cli import main as _main

    sys.exit(_main())
