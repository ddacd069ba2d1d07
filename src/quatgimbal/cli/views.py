"""Watching a run, for every command that runs the gimbal: ``--rerun FILE.rrd``,
``--rerun-spawn`` and ``--rerun-serve`` (a Rerun recording, or a live stream to a viewer:
:mod:`quatgimbal.viz.rerun_log`) and ``--viewer`` (MuJoCo's passive viewer on a simulated
run, paced to real time, with the target frame drawn: :mod:`quatgimbal.viz.viewer`).

A command calls :func:`gimbal_options` before it opens the gimbal (a flag that cannot work
here refuses the run before anything moves), opens :class:`RunViews` for the run, passes
``views.observers(gimbal)`` to the loop, calls ``views.finish(record_folder)`` however
the run ends and ``views.report()`` after its summary.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from ..errors import ConfigError

SERVE_POLL_S = 0.5


def add_view_options(p) -> None:
    """``--rerun FILE.rrd`` | ``--rerun-spawn`` | ``--rerun-serve``, and ``--viewer``."""
    group = p.add_mutually_exclusive_group()
    group.add_argument("--rerun", metavar="FILE.rrd",
                       help="also write a Rerun recording of the run (open it with `rerun FILE.rrd`)")
    group.add_argument("--rerun-spawn", action="store_true",
                       help="stream the run live to a Rerun viewer started here (needs a display)")
    group.add_argument("--rerun-serve", action="store_true",
                       help="serve the run over gRPC for `rerun --connect URI` (kept served until Ctrl-C)")
    p.add_argument("--viewer", action="store_true",
                   help="simulator: watch in MuJoCo's viewer, paced to real time (needs a display)")


def wants_rerun(args) -> bool:
    return bool(getattr(args, "rerun", None) or getattr(args, "rerun_spawn", False)
                or getattr(args, "rerun_serve", False))


def gimbal_options(args, cfg) -> dict:
    """Check the view flags against ``cfg`` and this machine; the backend options they need."""
    from ..viz.viewer import check_display

    if wants_rerun(args):
        from ..viz.rerun_log import import_rerun

        import_rerun()
        if getattr(args, "rerun_spawn", False):
            check_display("--rerun-spawn")
    if not getattr(args, "viewer", False):
        return {}
    if cfg.backend.kind != "sim":
        raise ConfigError(f"{cfg.path}: --viewer shows the MuJoCo simulation; this config drives real servos "
                          f"(backend.kind = {cfg.backend.kind!r}): watch them with --rerun-spawn instead")
    check_display("--viewer")
    return {"viewer": True, "realtime": True}


class RunViews:
    """The Rerun stream and the viewer's target frame of one run (see the module doc).

    ``name`` names the recording; ``look_distance`` (m) is how far along the target's
    forward axis ``/gimbal/look_at`` is drawn (``move --look-at``: the given vector's length).
    """

    def __init__(self, args, cfg, chain, name: str, look_distance: float = 1.0):
        self.chain = chain
        self.viewer = bool(getattr(args, "viewer", False))
        self.file = Path(args.rerun) if getattr(args, "rerun", None) else None
        self.serve = bool(getattr(args, "rerun_serve", False))
        self.log = None
        self.ticks = self.failure = None  # set when the stream is closed
        if not wants_rerun(args):
            return
        from ..viz.geometry import geometry_for
        from ..viz.rerun_log import RerunLog, open_stream

        geometry = geometry_for(cfg)
        rec, uri = open_stream(file=self.file, spawn=bool(getattr(args, "rerun_spawn", False)),
                               serve=self.serve, name=name)
        self.log = RerunLog(rec, chain, geometry, look_distance=look_distance)
        if geometry is None:
            print(f"rerun: {cfg.path} names no MuJoCo model (backend.twin_model), so the recording has the "
                  f"frames and time series but no gimbal model")
        if uri is not None:
            print(f"rerun: serving the run at {uri}; watch it with `rerun --connect {uri}`")

    def tick_observers(self) -> list:
        """The controller's observers ``f(TickData)``: the Rerun log, live in every column."""
        return [self.log.tick_observer()] if self.log is not None else []

    def observers(self, gimbal) -> list:
        """The loop observers ``f(t, state, cmd)`` for ``gimbal`` (the viewer's target frame)."""
        observers = []
        if self.viewer:
            from ..viz.viewer import TargetFrameDrawer

            observers.append(TargetFrameDrawer(gimbal, self.chain))
        return observers

    def finish(self, folder, completed: bool = True) -> None:
        """Add the record's targets (``folder/run.csv``) and close the stream. A ``--rerun-serve`` stream of a completed run stays open for :meth:`report`."""
        if self.log is None:
            return
        run_csv = Path(folder) / "run.csv" if folder is not None else None
        try:
            self.log.flush()
            if run_csv is not None and run_csv.is_file() and not self.log.targets_live:
                from .plot import read_run

                self.log.log_record_targets(read_run(folder))
        finally:
            if not (self.serve and completed):
                self._close()

    def report(self) -> None:
        """After the summary: where the recording went; with ``--rerun-serve``, keep serving
        the finished run to late viewers until Ctrl-C (the gimbal is closed by then)."""
        if self.failure is not None:
            print(f"quatgimbal: warning: rerun: the stream failed ({self.failure}); the run and its record "
                  f"are complete: `quatgimbal plot RUN_DIR --rerun FILE.rrd` writes the recording from it",
                  file=sys.stderr)
        elif self.file is not None and self.ticks is not None:
            print(f"  rerun: {self.file} ({self.ticks} ticks; open it with `rerun {self.file}`)")
        if self.log is None:
            return
        print("rerun: the run is over; still serving it for late viewers, Ctrl-C to stop")
        try:
            while True:
                time.sleep(SERVE_POLL_S)
        except KeyboardInterrupt:
            print()
        finally:
            self._close()

    def _close(self) -> None:
        log, self.log = self.log, None
        log.close()
        self.ticks, self.failure = log.ticks, log.failure
