"""Options that several commands share, defined once."""

from __future__ import annotations

DEFAULT_CONFIG = "configs/sim-3axis.toml"


def add_config(p, default=DEFAULT_CONFIG) -> None:
    """``--config``: the gimbal config TOML."""
    p.add_argument("--config", default=default, help=f"gimbal config TOML (default: {default})")


def add_run_options(p, command: str, out_default: str | None = None) -> None:
    """The options of every command that runs the gimbal: config, record folder, rate, port,
    and the ways to watch the run (``--rerun``, ``--rerun-spawn``, ``--rerun-serve``, ``--viewer``)."""
    from .views import add_view_options

    add_config(p)
    p.add_argument("--out", default=out_default,
                   help=f"record folder (default: {out_default or 'runs/' + command + '-<timestamp>'})")
    p.add_argument("--rate", type=float, default=200.0, help="control rate in Hz (default 200)")
    p.add_argument("--port", help="serial port, overriding the config's (Dynamixel configs)")
    p.add_argument("--realtime", action="store_true", help="pace the simulation to the wall clock")
    add_view_options(p)
