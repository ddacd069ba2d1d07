"""``quatgimbal emulate``, ``scan`` and ``reboot``: the servo bus from the command line."""

from __future__ import annotations

import sys

from .. import config as config_module
from ..errors import ConfigError
from .options import add_config


#: the exit status when the bus answered but not as it should (no servo, a servo still faulted)
EXIT_BUS = 1


def scan(args):
    from ..dynamixel.tools import format_scan, scan as scan_port

    def trying(baud: int) -> None:
        print(f"scan: {args.port} at {baud} baud ...", file=sys.stderr, flush=True)

    results = scan_port(args.port, args.baud, on_baud=trying)
    if not results:
        print(f"quatgimbal: error: {format_scan(results, args.port, args.baud)}", file=sys.stderr)
        return EXIT_BUS
    print(format_scan(results, args.port, args.baud))
    return 0


def reboot(args):
    from .paths import config_path
    from ..dynamixel.tools import format_reboot, reboot_faulted

    if args.config is None:
        raise ConfigError("reboot: --config is required (it names the servos, their IDs and the baud)")
    cfg = config_module.load(config_path(args.config))
    if cfg.backend.kind != "dynamixel":
        raise ConfigError(f"{cfg.path}: reboot needs a Dynamixel config (backend.kind = 'dynamixel')")
    report = reboot_faulted(cfg, port=args.port, all=args.all)
    print(format_reboot(report))
    if report.ok:
        return 0
    silent = [f"{r.joint} (ID {r.id})" for r in report.results if not r.answered]
    faulted = [f"{r.joint} (ID {r.id})" for r in report.results if r.answered and (r.remaining or r.cleared is False)]
    problems = ([f"did not answer: {', '.join(silent)}"] if silent else []) + \
               ([f"still faulted: {', '.join(faulted)}"] if faulted else [])
    print(f"quatgimbal: error: reboot incomplete ({'; '.join(problems)})", file=sys.stderr)
    return EXIT_BUS


def emulate(args):
    from .paths import config_path
    from ..emulator import FaultOptions, parse_fault_spec, run_emulator

    faults = FaultOptions(drop_fraction=args.drop, corrupt_fraction=args.corrupt, latency_s=args.latency,
                          silenced_ids=tuple(args.silence),
                          hardware_errors=tuple(parse_fault_spec(s) for s in args.fault),
                          close_after_s=args.close_after)
    common = dict(link=args.link, wire_timing=not args.no_wire_timing, seed=args.seed, faults=faults,
                  print_fn=_print_flushed)
    if args.config:
        if args.ids:
            raise ConfigError("emulate: give either --config (a gimbal) or --ids (free servos), not both")
        from ..emulator.twin import twin_emulator_options

        cfg = config_module.load(config_path(args.config))
        ids, model, options = twin_emulator_options(cfg)
        run_emulator(ids, model, baud=args.baud or cfg.backend.baud, **common, **options)
        return 0
    if not args.ids:
        raise ConfigError("emulate: give --config CONFIG (a gimbal's servos) or --ids 1,2 (free servos)")
    try:
        ids = [int(x) for x in args.ids.split(",") if x.strip()]
    except ValueError:
        raise ConfigError(f"--ids: expected comma-separated servo IDs such as 1,2,3, got {args.ids!r}") from None
    run_emulator(ids, args.model, baud=args.baud or 57600, connect="one_at_a_time" if args.one_at_a_time else "all",
                 **common)
    return 0


def register(sub) -> None:
    """Add ``emulate``, ``scan`` and ``reboot`` to the subcommands ``sub``."""
    p = sub.add_parser("emulate", help="emulate Dynamixel servos on a pseudo-terminal")
    p.add_argument("--config", help="emulate this gimbal's servos (a digital twin of the MuJoCo gimbal)")
    p.add_argument("--ids", help="comma-separated IDs of free servos (without --config), e.g. 1,2; a repeated ID "
                                 "is several servos sharing it (1,1,1: three factory-new servos)")
    p.add_argument("--model", default="XM430-W350", help="servo model for --ids (default XM430-W350)")
    p.add_argument("--baud", type=int, help="bus baud rate (default: the config's, or 57600 for free servos)")
    p.add_argument("--link", help="also make a stable symlink to the pseudo-terminal at this path")
    p.add_argument("--no-wire-timing", action="store_true", help="answer instantly (no transfer time)")
    p.add_argument("--drop", type=float, default=0.0, help="fraction of replies to drop (0..1)")
    p.add_argument("--corrupt", type=float, default=0.0, help="fraction of replies to corrupt (0..1)")
    p.add_argument("--latency", type=float, default=0.0, help="extra reply latency in s")
    p.add_argument("--silence", type=int, action="append", default=[], metavar="ID",
                   help="this servo never answers (repeatable)")
    p.add_argument("--fault", action="append", default=[], metavar="ID:KIND@T",
                   help="latch a hardware error, e.g. 3:overload@5 (kinds: overload, overheating, "
                        "voltage, electrical_shock, encoder)")
    p.add_argument("--close-after", type=float, help="close the port after this many seconds")
    p.add_argument("--seed", type=int, default=0, help="random seed for the fault injection")
    p.add_argument("--one-at-a-time", action="store_true",
                   help="plug in only the first servo; the next one when the host looks for servos after the last "
                        "got a new ID or baud (what a user does during `quatgimbal setup`)")
    p.set_defaults(func=emulate)

    p = sub.add_parser("scan", help="list the Dynamixel servos on a port")
    p.add_argument("--port", required=True)
    p.add_argument("--baud", type=int, action="append",
                   help="baud rate(s) to try (repeatable; default: all standard rates)")
    p.set_defaults(func=scan)

    p = sub.add_parser("reboot", help="reboot the servos that latched a hardware error")
    add_config(p, default=None)
    p.add_argument("--port", help="serial port (overrides the config's)")
    p.add_argument("--all", action="store_true", help="reboot every configured servo")
    p.set_defaults(func=reboot)


def _print_flushed(line: str) -> None:
    print(line, flush=True)
