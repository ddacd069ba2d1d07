"""Rerun recordings of gimbal runs (the ``viz`` extra: ``pip install 'quatgimbal[viz]'``).

One recording per run, on the timeline ``time``: the gimbal's own clock in seconds (negative
during the approach from the present pose, as in ``run.csv``). Entity paths:

- ``/gimbal``: the gimbal base frame (x forward, y left, z up; the view is z up), with the
  base's orientation in the world at every tick where it is known (the simulator's base
  IMU; a record's ``meas_q`` over the forward kinematics of its joints), identity on a
  fixed base;
- ``/gimbal/model/<body>``: each body of the gimbal's MJCF, its pose in the base frame at
  every tick (forward kinematics of the measured joints); ``/gimbal/model/<body>/<geom>``
  the body's geoms (boxes, cylinders, capsules, ellipsoids, meshes), static;
- ``/gimbal/frames/base``, ``/gimbal/frames/target``, ``/gimbal/frames/measured``: the base
  frame (static), the orientation asked for and forward kinematics of the measured joints,
  as 3D transforms (quaternions x, y, z, w, which is how Rerun takes them) drawn as axes;
- ``/gimbal/look_at``: the point the target frame looks at (``look_distance`` m along the
  camera's forward axis, e.g. the ``--look-at`` vector itself);
- ``/joints/<joint>/command``, ``/measured``, ``/error`` (deg; error = command - measured),
  ``/effort`` (N·m in simulation, the servo's current or load on hardware),
  ``/temperature`` (°C) and ``/status`` (text: "ok", "overload", ...);
- ``/orientation/error_deg``: the orientation error of ``run.csv`` (deg);
- ``/mode``: what the loop is doing (text: "approach" before t = 0, then "track").

Rows are sent in columns every ``flush_period`` s of gimbal time (0.2 s: 40 ticks at 200 Hz),
so logging costs little per tick and a live viewer lags by at most that.
"""

from __future__ import annotations

import math
import shutil
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import quaternion as quat
from ..errors import MissingDependency

APPLICATION_ID = "quatgimbal"
TIMELINE = "time"
ROOT = "/gimbal"
MODEL = "/gimbal/model"
FRAME_BASE = "/gimbal/frames/base"
FRAME_TARGET = "/gimbal/frames/target"
FRAME_MEASURED = "/gimbal/frames/measured"
LOOK_AT = "/gimbal/look_at"
JOINTS = "/joints"
JOINT_SERIES = ("command", "measured", "error", "effort", "temperature", "status")
ORIENTATION_ERROR = "/orientation/error_deg"
MODE = "/mode"
FLUSH_PERIOD_S = 0.2  # s of gimbal time between sends: the live lag; Rerun costs ~0.2 ms a send
AXIS_LENGTH = 0.08  # m: the drawn frames' axes
EYE_POSITION = (0.45, -0.35, 0.25)  # m, base frame: where the 3D view looks at the gimbal from
QUAT_COLUMNS = ("qx", "qy", "qz", "qw")


def import_rerun():
    """``rerun`` or a clear MissingDependency."""
    try:
        import rerun
    except ImportError:
        raise MissingDependency("Rerun recordings need rerun-sdk: pip install 'quatgimbal[viz]'") from None
    return rerun


def joint_entity(joint: str, series: str) -> str:
    """The entity path of one joint's time series (``series`` in JOINT_SERIES)."""
    return f"{JOINTS}/{joint}/{series}"


def open_stream(*, file: str | Path | None = None, spawn: bool = False, serve: bool = False,
                name: str = "run"):
    """A Rerun recording stream that saves to ``file`` (.rrd), spawns a viewer (``spawn``)
    or serves the stream over gRPC (``serve``; the URI is in ``stream.served_uri``).
    Exactly one of the three. Returns (stream, uri or None)."""
    rr = import_rerun()
    if sum((file is not None, spawn, serve)) != 1:
        raise ValueError("open_stream: give exactly one of file, spawn, serve")
    rec = rr.RecordingStream(APPLICATION_ID)
    rec.send_recording_name(name)
    uri = None
    if file is not None:
        Path(file).parent.mkdir(parents=True, exist_ok=True)
        rec.save(str(file))
    elif spawn:
        rr.spawn(executable_path=_viewer_executable(), recording=rec)
    else:
        # rerun-sdk 0.47 renamed serve_grpc (0.46) to serve_relay
        serve = getattr(rec, "serve_relay", None) or rec.serve_grpc
        uri = serve()
    return rec, uri


def _viewer_executable() -> str:
    """The ``rerun`` viewer rerun-sdk installed: on PATH, or beside this Python (a venv's
    bin/, which need not be on PATH)."""
    found = shutil.which("rerun") or shutil.which("rerun", path=str(Path(sys.executable).parent))
    if found is None:
        raise MissingDependency("--rerun-spawn: the `rerun` viewer is not on PATH nor beside this Python; "
                                "reinstall rerun-sdk (pip install 'quatgimbal[viz]') or write a file with --rerun")
    return found


class RerunLog:
    """Logs one run to a Rerun recording stream ``rec``.

    ``chain`` is the gimbal's :class:`quatgimbal.kinematics.Chain` (joint names, forward
    kinematics, camera forward axis); ``geometry`` a
    :class:`quatgimbal.viz.geometry.GimbalGeometry` to draw and animate (None: frames and
    series only). Live: :meth:`observer_for` gives the control loop's per-tick observer
    (``f(t, state, cmd)``); :meth:`tick` takes the target and error too where a loop has
    them. From a record: :meth:`log_record`. Call :meth:`close` at the end.
    """

    def __init__(self, rec, chain, geometry=None, *, look_distance: float = 1.0,
                 flush_period: float = FLUSH_PERIOD_S):
        self.rr = import_rerun()
        self.rec = rec
        self.chain = chain
        self.joints = tuple(chain.names)
        self.geometry = geometry
        self.look_distance = float(look_distance)
        self.flush_period = float(flush_period)
        self.ticks = 0
        self.failure: str | None = None  # why the stream stopped taking data, if it did
        self.targets_live = False  # the loop passed its targets to tick()
        self._rows: list[_Tick] = []
        self._log_static()

    # ----------------------------------------------------------------- live
    def observer_for(self, gimbal):
        """The control loop's per-tick observer ``f(t, state, cmd)`` for ``gimbal`` (whose
        ``base_imu()``, where it has one, gives the base's orientation). The loop does not
        pass its target to observers: :meth:`log_record_targets` adds it from the record."""

        def observe(t, state, cmd) -> None:
            imu = gimbal.base_imu()
            self.tick(t, state, cmd, base_q=None if imu is None else imu.q)

        return observe

    def tick_observer(self):
        """The controller's per-tick observer ``f(TickData)``: everything live, the target
        (turned from the world into the base frame), the orientation error and the mode's
        name included, so nothing is added from the record afterwards."""
        from ..control.summary import TrackingError

        error_of = TrackingError(self.chain)

        def observe(d) -> None:
            base_inv = quat.conjugate(d.base_q)
            target = quat.multiply(base_inv, d.target_q)
            error = error_of(target, quat.multiply(base_inv, d.meas_q))
            self.tick(d.t, d.state, d.command, target_q=target, error_deg=error, mode=d.mode, base_q=d.base_q)

        return observe

    def tick(self, t: float, state, cmd, target_q=None, error_deg: float | None = None,
             mode: str | None = None, base_q=None) -> None:
        """Buffer one tick: ``state`` a JointState, ``cmd`` the commanded angles (rad);
        optionally the target (x, y, z, w, base frame), orientation error (deg), mode and
        the base's orientation in the world (x, y, z, w)."""
        self._rows.append(_Tick(t=float(t), meas=np.array(state.positions, float), cmd=np.array(cmd, float),
                                effort=np.array(state.effort, float),
                                temperature=np.array(state.temperature, float), status=tuple(state.status),
                                target_q=None if target_q is None else np.array(target_q, float),
                                error_deg=math.nan if error_deg is None else float(error_deg),
                                mode=mode or _phase(t), base_q=None if base_q is None else np.array(base_q, float)))
        self.ticks += 1
        if self.failure is not None:
            self._rows.clear()
        elif t - self._rows[0].t >= self.flush_period:
            self.flush()

    def flush(self) -> None:
        """Send the buffered ticks. A stream that fails (a live viewer gone) is recorded in
        ``failure`` and logging stops, but the run goes on: watching never stops a gimbal."""
        if not self._rows:
            return
        rows, self._rows = self._rows, []
        try:
            self._send_rows(rows)
        except RuntimeError as exc:  # rerun's sinks report a severed stream so
            self.failure = str(exc)

    def _send_rows(self, rows: list[_Tick]) -> None:
        t = np.array([r.t for r in rows])
        meas = np.array([r.meas for r in rows])
        times = self._times(t)
        self._send_joints(times, np.array([r.cmd for r in rows]), meas)
        self._send_scalars(times, "effort", np.array([r.effort for r in rows]))
        self._send_scalars(times, "temperature", np.array([r.temperature for r in rows]))
        self._send_status(times, [r.status for r in rows])
        self._send_pose(times, meas)
        self._send_text(times, MODE, [r.mode for r in rows])
        if all(r.base_q is not None for r in rows):
            base_q = np.array([r.base_q for r in rows])
            self.rec.send_columns(ROOT, times, self.rr.Transform3D.columns(quaternion=base_q))
        if all(r.target_q is not None for r in rows):
            self.targets_live = True
            self.log_targets(t, np.array([r.target_q for r in rows]), np.array([r.error_deg for r in rows]))

    def close(self) -> None:
        """Send what is buffered and finish the stream (a file gets its footer); a failure
        is left in ``failure``."""
        self.flush()
        try:
            self.rec.flush()
            self.rec.disconnect()
        except RuntimeError as exc:
            self.failure = self.failure or str(exc)

    # ----------------------------------------------------------------- from a record
    def log_record(self, columns: dict) -> int:
        """Log a recorded run from its ``run.csv`` columns (name -> array, see
        :mod:`quatgimbal.control.record`): joints, model, frames, look-at point, error and
        mode (the record has no effort, temperature or status). Returns the rows."""
        t = np.asarray(columns["t"], float)
        cmd = _stack(columns, [f"cmd_{j}_rad" for j in self.joints])
        meas = _stack(columns, [f"meas_{j}_rad" for j in self.joints])
        times = self._times(t)
        self._send_joints(times, cmd, meas)
        self._send_pose(times, meas)
        modes = columns.get("mode")
        self._send_text(times, MODE, [str(m) for m in modes] if modes is not None else [_phase(x) for x in t])
        self.rec.send_columns(ROOT, times, self.rr.Transform3D.columns(quaternion=self._record_base(columns)))
        self.log_record_targets(columns)
        self.ticks = len(t)
        return len(t)

    def log_record_targets(self, columns: dict) -> None:
        """The target frame, look-at point and orientation error from ``run.csv`` columns:
        what a live run's observer does not see. A record's quaternions are in the world
        where the base moves (``replay --mode base``); the target is logged in the base frame."""
        base_q = self._record_base(columns)
        target_q = _stack(columns, [f"target_{c}" for c in QUAT_COLUMNS])
        self.log_targets(np.asarray(columns["t"], float), quat.multiply(quat.conjugate(base_q), target_q),
                         np.asarray(columns["error_deg"], float))

    def _record_base(self, columns: dict) -> np.ndarray:
        """The base's orientation per row: the record's measured orientation (``meas_q``,
        in the world) over the forward kinematics of its measured joints (identity on a
        fixed base)."""
        meas = _stack(columns, [f"meas_{j}_rad" for j in self.joints])
        meas_q = _stack(columns, [f"meas_{c}" for c in QUAT_COLUMNS])
        return quat.normalize(quat.multiply(meas_q, quat.conjugate(self.chain.forward(meas))))

    def log_targets(self, t, target_q, error_deg) -> None:
        """Target frames (N, 4: x, y, z, w in the base frame), their look-at points and the
        orientation error (deg)."""
        rr = self.rr
        times = self._times(t)
        self.rec.send_columns(FRAME_TARGET, times, rr.Transform3D.columns(quaternion=target_q))
        forward = quat.rotate(target_q, np.asarray(self.chain.forward_axis, float))
        self.rec.send_columns(LOOK_AT, times, rr.Points3D.columns(positions=forward * self.look_distance))
        self.rec.send_columns(ORIENTATION_ERROR, times, rr.Scalars.columns(scalars=error_deg))

    # ----------------------------------------------------------------- columns
    def _times(self, t):
        return [self.rr.TimeColumn(TIMELINE, duration=t)]

    def _send_scalars(self, times, series: str, values) -> None:
        for i, joint in enumerate(self.joints):
            self.rec.send_columns(joint_entity(joint, series), times,
                                  self.rr.Scalars.columns(scalars=values[:, i]))

    def _send_joints(self, times, cmd, meas) -> None:
        self._send_scalars(times, "command", np.degrees(cmd))
        self._send_scalars(times, "measured", np.degrees(meas))
        self._send_scalars(times, "error", np.degrees(cmd - meas))

    def _send_status(self, times, statuses) -> None:
        for i, joint in enumerate(self.joints):
            texts = [s[i] for s in statuses]
            levels = ["INFO" if s == "ok" else "WARN" for s in texts]
            self.rec.send_columns(joint_entity(joint, "status"), times,
                                  self.rr.TextLog.columns(text=texts, level=levels))

    def _send_text(self, times, entity: str, texts) -> None:
        self.rec.send_columns(entity, times, self.rr.TextLog.columns(text=texts))

    def _send_pose(self, times, meas) -> None:
        """The measured frame (base frame) and, with a geometry, every body's pose."""
        rr = self.rr
        meas_q = self.chain.forward(meas)
        self.rec.send_columns(FRAME_MEASURED, times, rr.Transform3D.columns(quaternion=meas_q))
        if self.geometry is None:
            return
        trans, rots = self.geometry.poses(meas)
        for k, body in enumerate(self.geometry.body_names):
            self.rec.send_columns(f"{MODEL}/{body}", times,
                                  rr.Transform3D.columns(translation=trans[:, k], quaternion=rots[:, k]))

    # ----------------------------------------------------------------- static
    def _log_static(self) -> None:
        rr, rec = self.rr, self.rec
        rec.send_blueprint(layout(rr, self.joints))
        rec.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        for path in (FRAME_BASE, FRAME_TARGET, FRAME_MEASURED):
            rec.log(path, rr.TransformAxes3D(AXIS_LENGTH), static=True)
        rec.log(LOOK_AT, rr.Points3D.from_fields(radii=0.01, colors=[255, 200, 0]), static=True)
        for joint in self.joints:
            for series in ("command", "measured", "error", "effort", "temperature"):
                rec.log(joint_entity(joint, series), rr.SeriesLines(names=f"{joint} {series}"), static=True)
        rec.log(ORIENTATION_ERROR, rr.SeriesLines(names="orientation error (deg)"), static=True)
        if self.geometry is not None:
            for geom in self.geometry.geoms:
                path = f"{MODEL}/{geom.body}/{geom.name}"
                rec.log(path, rr.Transform3D(translation=geom.pos, quaternion=geom.quat), static=True)
                rec.log(path, _shape(rr, geom), static=True)


def layout(rr, joints) -> object:
    """The viewer layout a recording opens with: the 3D gimbal on the left; joint angles,
    errors, effort / temperature and the mode / status log on the right."""
    bp = rr.blueprint

    def series(*names: str) -> list[str]:
        return [joint_entity(j, n) for j in joints for n in names]

    return bp.Blueprint(bp.Horizontal(
        bp.Spatial3DView(origin="/", contents=[f"{ROOT}/**"], name="gimbal",
                         eye_controls=bp.archetypes.EyeControls3D(position=EYE_POSITION, look_target=[0.0, 0.0, 0.05],
                                                                  eye_up=[0.0, 0.0, 1.0])),
        bp.Vertical(
            bp.TimeSeriesView(origin="/", contents=series("command", "measured"), name="joint angles (deg)"),
            bp.TimeSeriesView(origin="/", contents=series("error") + [ORIENTATION_ERROR], name="errors (deg)"),
            bp.Tabs(bp.TimeSeriesView(origin="/", contents=series("effort"), name="effort"),
                    bp.TimeSeriesView(origin="/", contents=series("temperature"), name="temperature (°C)")),
            bp.TextLogView(origin="/", contents=[MODE] + series("status"), name="mode and status"),
        ),
        column_shares=[3, 2]), collapse_panels=False)


@dataclass
class _Tick:
    """One buffered tick (see :meth:`RerunLog.tick`)."""

    t: float
    meas: np.ndarray
    cmd: np.ndarray
    effort: np.ndarray
    temperature: np.ndarray
    status: tuple[str, ...]
    target_q: np.ndarray | None
    error_deg: float
    mode: str
    base_q: np.ndarray | None


def _phase(t: float) -> str:
    return "approach" if t < 0.0 else "track"


def _stack(columns: dict, names) -> np.ndarray:
    return np.column_stack([np.asarray(columns[n], float) for n in names])


def _shape(rr, geom):
    """The Rerun archetype that draws a MuJoCo geom in its own frame."""
    color = [np.clip(np.asarray(geom.rgba) * 255.0, 0, 255).astype(np.uint8)]
    s = geom.size
    if geom.kind == "box":
        return rr.Boxes3D(half_sizes=[s], colors=color, fill_mode="solid")
    if geom.kind == "cylinder":
        return rr.Cylinders3D(lengths=[2.0 * s[1]], radii=[s[0]], colors=color, fill_mode="solid")
    if geom.kind == "capsule":  # Rerun's runs from the origin along +z
        return rr.Capsules3D(lengths=[2.0 * s[1]], radii=[s[0]], translations=[[0.0, 0.0, -s[1]]],
                             colors=color, fill_mode="solid")
    if geom.kind == "sphere":
        return rr.Ellipsoids3D(radii=[s[0]], colors=color, fill_mode="solid")
    if geom.kind == "ellipsoid":
        return rr.Ellipsoids3D(half_sizes=[s], colors=color, fill_mode="solid")
    return rr.Mesh3D(vertex_positions=geom.vertices, triangle_indices=geom.faces, albedo_factor=color[0])
