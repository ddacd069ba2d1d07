"""``quatgimbal servo list|set-id|set-baud|factory-reset`` and ``quatgimbal setup``: bring-up
of new servos from the command line (see :mod:`quatgimbal.dynamixel.bringup`)."""

from __future__ import annotations

from .. import config as config_module
from ..errors import ConfigError
from .options import add_config


def _say(line: str) -> None:
    print(line, flush=True)


def _trying(baud: int) -> None:
    print(f"trying {baud} baud ...", flush=True)


def servo_list(args) -> int:
    from ..dynamixel.bringup import list_servos
    from ..dynamixel.tools import format_scan
    from ..errors import BackendError

    servos, garbled = list_servos(args.port, args.baud, on_baud=_trying)
    if servos:
        print(format_servos(servos))
    if garbled:
        bauds = ", ".join(map(str, garbled))
        raise BackendError(f"at {bauds} baud on {args.port} the answers collide: more than one servo shares an ID "
                           f"(factory-new servos are all ID 1): connect them one at a time "
                           f"(`quatgimbal setup` does this) or give each its own ID with `servo set-id`")
    if not servos:
        raise BackendError(format_scan([], args.port, args.baud))
    return 0


def format_servos(servos) -> str:
    """The ``servo list`` table: one row per servo."""
    header = (f"{'ID':>3}  {'model':<12} {'firmware':>8} {'baud':>8}  {'mode':<22} {'torque':<6} "
              f"{'hardware error':<16} {'voltage':>8} {'temp':>6}")
    rows = [header]
    for s in servos:
        torque = "?" if s.torque is None else ("on" if s.torque else "off")
        error = "?" if s.hardware_errors is None else (", ".join(s.hardware_errors) or "none")
        voltage = "?" if s.voltage_v is None else f"{s.voltage_v:.1f} V"
        temperature = "?" if s.temperature_c is None else f"{s.temperature_c} C"
        rows.append(f"{s.id:>3}  {s.model_name:<12} {s.firmware:>8} {s.baud:>8}  {s.mode_name:<22} {torque:<6} "
                    f"{error:<16} {voltage:>8} {temperature:>6}")
    return "\n".join(rows)


def _changed(change) -> None:
    print(f"{change.model_name}: ID {change.old_id} at {change.old_baud} baud -> ID {change.new_id} at "
          f"{change.new_baud} baud, verified by ping")


def set_id(args) -> int:
    from ..dynamixel.bringup import set_id as set_servo_id

    _changed(set_servo_id(args.port, args.id, args.new_id, baud=args.from_baud, on_baud=_trying))
    return 0


def set_baud(args) -> int:
    from ..dynamixel.bringup import set_baud as set_servo_baud

    _changed(set_servo_baud(args.port, args.id, args.baud, baud=args.from_baud, on_baud=_trying))
    return 0


def factory_reset(args) -> int:
    from ..dynamixel.bringup import RESET_ALL, RESET_KEEP_ID, RESET_KEEP_ID_AND_BAUD, factory_reset as reset

    option = RESET_KEEP_ID_AND_BAUD if args.keep_id_baud else RESET_KEEP_ID if args.keep_id else RESET_ALL
    kept = {RESET_ALL: "ID and baud go back to 1 and 57600", RESET_KEEP_ID: "the ID is kept",
            RESET_KEEP_ID_AND_BAUD: "ID and baud are kept"}[option]
    if not args.yes:
        _confirm(f"factory-reset the servo at ID {args.id} ({kept}; every other setting returns to its default)?")
    change = reset(args.port, args.id, option, baud=args.from_baud, on_baud=_trying)
    print(f"{change.model_name}: factory reset (0x{option:02X}); it answers at ID {change.new_id}, "
          f"{change.new_baud} baud")
    return 0


def _confirm(question: str) -> None:
    answer = input(f"{question} [y/N] ").strip().lower()
    if answer not in ("y", "yes"):
        raise ConfigError("cancelled: nothing was changed (--yes skips this question)")


def setup(args) -> int:
    from ..dynamixel.setup import bring_up
    from .paths import config_path

    if args.config is None:
        raise ConfigError("setup: --config is required (it names each joint's servo model, ID and the baud)")
    cfg = config_module.load(config_path(args.config))
    if cfg.backend.kind != "dynamixel":
        raise ConfigError(f"{cfg.path}: setup needs a Dynamixel config (backend.kind = 'dynamixel')")
    port = args.port or cfg.backend.port

    def ask(message: str) -> None:
        if args.yes:
            print(f"{message} (waiting up to {args.wait:.0f} s)", flush=True)
        else:
            input(f"{message}, then press Enter ")

    steps = bring_up(cfg, port, ask=ask, say=_say, wait_s=args.wait)
    ids = ", ".join(f"{s.joint} = ID {s.id}" for s in steps)
    print(f"setup done: {ids}, all at {cfg.backend.baud} baud on {port}; next: "
          f"`quatgimbal calibrate --config {args.config} --port {port}`")
    return 0


def register(sub) -> None:
    p = sub.add_parser("servo", help="list the servos on a port; set a servo's ID or baud rate; factory reset")
    actions = p.add_subparsers(dest="servo_command", required=True, metavar="ACTION")

    q = actions.add_parser("list", help="every servo on the port: ID, model, firmware, baud, mode, torque, "
                                        "hardware error, voltage, temperature")
    q.add_argument("--port", required=True)
    q.add_argument("--baud", type=int, action="append", help="baud rate(s) to try (repeatable; default: all)")
    q.set_defaults(func=servo_list)

    q = actions.add_parser("set-id", help="give one servo a new ID (refused if the ID is taken or two servos "
                                          "answer at the old one)")
    q.add_argument("--port", required=True)
    q.add_argument("--id", type=int, required=True, help="the servo's present ID")
    q.add_argument("--new-id", type=int, required=True)
    q.add_argument("--from-baud", type=int, help="the servo's present baud rate (default: found by trying each)")
    q.set_defaults(func=set_id)

    q = actions.add_parser("set-baud", help="set one servo's baud rate")
    q.add_argument("--port", required=True)
    q.add_argument("--id", type=int, required=True)
    q.add_argument("--baud", type=int, required=True, help="the new baud rate, e.g. 1000000")
    q.add_argument("--from-baud", type=int, help="the servo's present baud rate (default: found by trying each)")
    q.set_defaults(func=set_baud)

    q = actions.add_parser("factory-reset", help="reset one servo to its factory settings")
    q.add_argument("--port", required=True)
    q.add_argument("--id", type=int, required=True)
    keep = q.add_mutually_exclusive_group()
    keep.add_argument("--keep-id-baud", action="store_true", help="keep the ID and baud rate (option 0x02)")
    keep.add_argument("--keep-id", action="store_true", help="keep the ID only (option 0x01)")
    q.add_argument("--from-baud", type=int, help="the servo's present baud rate (default: found by trying each)")
    q.add_argument("--yes", action="store_true", help="do not ask for confirmation")
    q.set_defaults(func=factory_reset)

    p = sub.add_parser("setup", help="guided bring-up: connect the servos one at a time, each gets the config's "
                                     "ID and baud")
    add_config(p, default=None)
    p.add_argument("--port", help="serial port (default: the config's)")
    p.add_argument("--yes", action="store_true", help="do not wait for Enter: look for each servo as it appears")
    p.add_argument("--wait", type=float, default=60.0, help="seconds to wait for each servo (default 60)")
    p.set_defaults(func=setup)
