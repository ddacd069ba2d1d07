"""Tables the CLI prints at the end of a run."""

from __future__ import annotations

import math


def print_summary(result) -> None:
    """The short table a run prints at the end."""
    e = result.error
    rows = [
        ("record", str(result.folder)),
        ("trajectory", f"{result.duration:.2f} s, {result.ticks} ticks, {result.missed_ticks} missed"),
        ("wall time", f"{result.wall_time:.2f} s"),
        ("error RMS (moving)", f"{e.get('rms_moving_deg', math.nan):.3f}°"),
        ("error max", f"{e.get('max_deg', math.nan):.3f}°"),
        ("error final", f"{e.get('final_deg', math.nan):.3f}°"),
    ]
    scaling = result.time_scaling or {}
    if scaling.get("regions"):
        joints = sorted({f"{r['joint']} {r['limit']}" for r in scaling["regions"]})
        rows.append(("slowed down", f"{scaling['original_duration']:.2f} s -> {scaling['duration']:.2f} s "
                                    f"for the joint limits ({', '.join(joints)}; see summary.json)"))
    for line in getattr(result, "stop_errors", ()):
        rows.append(("stop error", line))
    print_rows(rows)


def print_rows(rows) -> None:
    """``(key, value)`` rows as an indented two-column table."""
    width = max(len(k) for k, _ in rows)
    for key, value in rows:
        print(f"  {key:<{width}}  {value}")
