"""``modur workspace``: the share of the sphere a connector reaches (Sec. IV-B, Fig. 4)."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

from api.cli._common import add_limit_flags, limits_from_args, print_json
from api.cli.progress import StatusLine
from api.workspace_report import figure4_json, result_json
from kinematics.constraints import ConstraintLimits
from kinematics.workspace import DEFAULT_TOLERANCE, WorkspaceResult, connector_band, workspace
from topology.errors import InputError
from topology.units import deg_to_rad, rad_to_deg

__all__ = ["register", "run"]

_MIN_RES_DEG, _MAX_RES_DEG = 0.25, 90.0


def register(sub: Any) -> None:
    p = sub.add_parser(
        "workspace",
        help="workspace of connector B or C, or the data and plots of Fig. 4",
        description=(
            "Fraction of the sphere that connector B or C can reach, with A and the other "
            "output connector free or fixed (degrees, module frame {O}: D at phi = -90, "
            "A at theta = 0). With --figures, the data and PNGs of Fig. 4 (a)-(e)."
        ),
    )
    p.add_argument("--connector", choices=("B", "C"), default="C", help="default C")
    add_limit_flags(p)
    p.add_argument(
        "--resolution",
        type=float,
        metavar="DEG",
        default=2.0,
        help="cell size of the reached connector's grid; divides 180 (default 2)",
    )
    p.add_argument("--fix-a", type=float, metavar="PHI", help="fix A at elevation PHI")
    p.add_argument("--fix-b", metavar="PHI,THETA", help="fix B (when measuring C)")
    p.add_argument("--fix-c", metavar="PHI,THETA", help="fix C (when measuring B)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument(
        "--tolerance",
        type=float,
        metavar="PP",
        help="stop when doubling the samples adds less (percentage points, default 0.1; "
        "with --chain percent of the volume, default 2)",
    )
    p.add_argument(
        "--max-samples",
        type=int,
        metavar="N",
        help="give up beyond N poses (default 2^28; with --chain 65536 valid states)",
    )
    p.add_argument(
        "--no-refine",
        dest="refine",
        action="store_false",
        help="uniform samples only (no growth into neighbouring cells)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--plot", metavar="FILE.png", help="draw the reached cells as a PNG map")
    p.add_argument(
        "--figures",
        metavar="DIR",
        help="write Fig. 4 (a)-(e) as PNGs and their data as fig4.json into DIR",
    )
    p.add_argument(
        "--sweep-resolution",
        type=float,
        metavar="DEG",
        default=5.0,
        help="with --figures: cell size of the enumerated B positions and of C (default 5)",
    )
    p.add_argument(
        "--chain",
        metavar="CONFIG",
        help="the workspace of a chain's end connector instead (with --end; docs/reach.md)",
    )
    p.add_argument("--end", metavar="MODULE.CONNECTOR", help="with --chain: the end connector")
    p.add_argument(
        "--cell", type=float, metavar="MM", help="with --chain: the cubic cell side (default 50)"
    )
    p.add_argument(
        "--max-modules", type=int, metavar="N", help="with --chain: modules nearest --end that move"
    )
    p.set_defaults(func=run)


def _resolution(flag: str, value: float) -> float:
    n = round(180.0 / value) if math.isfinite(value) and value > 0 else 0
    if not (_MIN_RES_DEG <= value <= _MAX_RES_DEG) or abs(n * value - 180.0) > 1e-9:
        raise InputError(
            f"{flag} {value:g}: must divide 180 deg and lie in "
            f"[{_MIN_RES_DEG:g}, {_MAX_RES_DEG:g}] (e.g. 1, 2, 3, 4, 5, 6, 9, 10)"
        )
    return deg_to_rad(value)


def _position(flag: str, text: str) -> tuple[float, float]:
    parts = text.split(",")
    try:
        phi, theta = (float(x) for x in parts)
    except ValueError:
        raise InputError(f"{flag} {text!r}: expected PHI,THETA in degrees, e.g. 0,240") from None
    if not (math.isfinite(phi) and math.isfinite(theta)) or abs(phi) > 90.0:
        raise InputError(f"{flag} {text!r}: need finite degrees with -90 <= PHI <= 90")
    return deg_to_rad(phi), deg_to_rad(theta)


def _fixed(
    args: argparse.Namespace, limits: ConstraintLimits
) -> tuple[float | None, tuple[float, float] | None]:
    fix_a = None
    if args.fix_a is not None:
        lo, hi = (rad_to_deg(x) for x in connector_band(limits))
        slack = rad_to_deg(limits.tol_rad)
        if not (math.isfinite(args.fix_a) and lo - slack <= args.fix_a <= hi + slack):
            raise InputError(f"--fix-a {args.fix_a:g}: A's arc is phi in [{lo:g}, {hi:g}] deg")
        fix_a = deg_to_rad(args.fix_a)
    own, other = ("--fix-b", "--fix-c") if args.connector == "B" else ("--fix-c", "--fix-b")
    given = {"--fix-b": args.fix_b, "--fix-c": args.fix_c}
    if given[own] is not None:
        raise InputError(
            f"{own}: {args.connector} is the connector being measured; "
            f"fix the other one with {other}"
        )
    text = given[other]
    return fix_a, None if text is None else _position(other, text)


def _writable(flag: str, path: Path, *, suffix: str | None = None) -> Path:
    if suffix is not None and path.suffix.lower() != suffix:
        raise InputError(f"{flag} {path}: the file name must end in {suffix}")
    parent = path.parent if suffix is not None else path
    if suffix is None:
        try:
            path.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise InputError(
                f"{flag} {path}: cannot create the directory ({exc.strerror})"
            ) from exc
    elif not parent.is_dir():
        raise InputError(f"{flag} {path}: the directory {parent} does not exist")
    return path


def _check_numbers(args: argparse.Namespace) -> None:
    if args.seed < 0:
        raise InputError(f"--seed {args.seed}: must be an integer >= 0")
    if args.tolerance is None:
        args.tolerance = 100 * DEFAULT_TOLERANCE
    if not (math.isfinite(args.tolerance) and 0 < args.tolerance < 100):
        raise InputError(f"--tolerance {args.tolerance:g}: must be in (0, 100) percentage points")
    if args.max_samples is not None and args.max_samples < 1:
        raise InputError(f"--max-samples {args.max_samples}: must be a positive integer")


def run(args: argparse.Namespace) -> int:
    if args.chain is not None or args.end is not None:
        from api.cli._chain_workspace import run_chain

        return run_chain(args)
    for flag in ("cell", "max_modules"):
        if getattr(args, flag) is not None:
            raise InputError(f"--{flag.replace('_', '-')}: only with --chain")
    limits = limits_from_args(args)
    res_rad = _resolution("--resolution", args.resolution)
    _check_numbers(args)
    if args.figures is not None:
        return _run_figures(args, limits, res_rad)
    fix_a, fix_other = _fixed(args, limits)
    plot = None if args.plot is None else _writable("--plot", Path(args.plot), suffix=".png")
    result = workspace(
        args.connector,
        fix_a_rad=fix_a,
        fix_other_rad=fix_other,
        limits=limits,
        resolution_rad=res_rad,
        seed=args.seed,
        tolerance=args.tolerance / 100.0,
        max_samples=args.max_samples if args.max_samples is not None else 1 << 28,
        refine=args.refine,
    )
    out = result_json(result)
    if plot is not None:
        from api.plots import plot_workspace  # matplotlib only when asked for

        _write("--plot", plot, lambda: plot_workspace(result, plot))
        out["plot"] = str(plot)
    if args.json:
        print_json(out)
    else:
        print(_summary(result))
    return 0


def _write(flag: str, path: Path, draw: Any) -> None:
    try:
        draw()
    except OSError as exc:
        raise InputError(f"{flag} {path}: cannot write ({exc.strerror or exc})") from exc


def _summary(result: WorkspaceResult) -> str:
    res = rad_to_deg(result.grid.resolution_rad)
    parts = []
    for name, pos in result_json(result)["fixed"].items():
        if pos is None:
            parts.append(f"{name} free")
        elif "theta_deg" in pos:
            parts.append(f"{name} at ({pos['phi_deg']:g}, {pos['theta_deg']:g})")
        else:
            parts.append(f"{name} at phi {pos['phi_deg']:g}")
    line = f"WS of {result.connector} ({', '.join(parts)}): {100 * result.ws:.3f} % of the sphere"
    how = f"{res:g}-deg cells, {result.method}, {result.samples:,} poses checked"
    if result.method == "sampled":
        state = "converged" if result.converged else "NOT converged"
        how += f", {state}: the last doubling added {100 * result.last_gain:.3f} pp"
    return f"{line}\n  ({how})"


def _run_figures(args: argparse.Namespace, limits: ConstraintLimits, res_rad: float) -> int:
    for flag in ("fix_a", "fix_b", "fix_c", "plot"):
        if getattr(args, flag) is not None:
            name = "--" + flag.replace("_", "-")
            raise InputError(f"{name}: not used with --figures (Fig. 4 fixes its own positions)")
    if args.connector != "C":
        raise InputError("--figures: Fig. 4 is about connector C; drop --connector B")
    sweep = _resolution("--sweep-resolution", args.sweep_resolution)
    directory = _writable("--figures", Path(args.figures))
    from api.plots import plot_figure4
    from kinematics.workspace_figures import figure4_data

    with StatusLine("Fig. 4") as status:  # on stderr, only on a terminal
        data = figure4_data(
            limits=limits,
            b_resolution_rad=sweep,
            c_resolution_rad=sweep,
            resolution_rad=res_rad,
            seed=args.seed,
            progress=status.update,
        )
        doc = figure4_json(data)
        files: list[Path] = []
        status.update("drawing the panels")
        _write("--figures", directory, lambda: files.extend(plot_figure4(data, directory)))
    data_path = directory / "fig4.json"
    text = json.dumps(doc, allow_nan=False) + "\n"
    _write("--figures", data_path, lambda: data_path.write_text(text, encoding="utf-8"))
    summary = {
        "figures": [str(f) for f in files],
        "data": str(data_path),
        "ws_free": data.free.ws,
        "wsa": doc["b_wsa"]["wsa"],
        "limits": doc["limits"],
    }
    if args.json:
        print_json(summary)
    else:
        print(f"Fig. 4 (a)-(e) written to {directory}: {', '.join(f.name for f in files)}")
        print(f"  WS of C with A and B free: {100 * data.free.ws:.3f} %; data in {data_path}")
    return 0
