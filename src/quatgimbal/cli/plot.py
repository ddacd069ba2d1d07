"""``plot.png`` of a recorded run: target vs measured orientation, joint angles, error.

Needs matplotlib (the ``viz`` extra); renders off screen (Agg).
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from ..errors import LogFormatError, MissingDependency
from ..control.record import QUAT, TEXT_COLUMNS


def read_run(folder: Path) -> dict[str, np.ndarray]:
    """The columns of ``folder/run.csv`` as arrays keyed by column name: floats, and text
    for the text columns (``mode``)."""
    path = Path(folder) / "run.csv"
    if not path.is_file():
        raise LogFormatError(f"{path}: no run.csv here (is {folder} a run folder written by quatgimbal?)")
    with path.open() as f:
        header = next(csv.reader(f), None)
    if not header or header[0] != "t":
        raise LogFormatError(f"{path}: line 1: expected a run.csv header starting with 't'")
    numeric = [i for i, name in enumerate(header) if name not in TEXT_COLUMNS]
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2, usecols=numeric)
    columns = {header[i]: data[:, k] for k, i in enumerate(numeric)}
    for i, name in enumerate(header):
        if name in TEXT_COLUMNS:
            columns[name] = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=1, usecols=[i], dtype=str)
    return {name: columns[name] for name in header}


def plot_run(folder: Path, title: str | None = None) -> Path:
    """Write ``folder/plot.png`` and return its path."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise MissingDependency("plotting needs matplotlib: pip install 'quatgimbal[viz]'") from None
    cols = read_run(folder)
    t = cols["t"]
    joints = [name[4:-4] for name in cols if name.startswith("cmd_") and name.endswith("_rad")]
    fig, axes = plt.subplots(3, 1, figsize=(10, 9), sharex=True, constrained_layout=True)

    ax = axes[0]
    for comp, color in zip(QUAT, ("C0", "C1", "C2", "C3")):
        ax.plot(t, cols[f"target_{comp}"], color=color, lw=1.5, label=f"target {comp}")
        ax.plot(t, cols[f"meas_{comp}"], color=color, lw=1, ls="--", label=f"measured {comp}")
    ax.set_ylabel("orientation\n(quaternion, x y z w)")
    ax.legend(ncol=4, fontsize=7, loc="upper right")

    ax = axes[1]
    for i, joint in enumerate(joints):
        color = f"C{i}"
        ax.plot(t, np.degrees(cols[f"cmd_{joint}_rad"]), color=color, lw=1.5, label=f"{joint} command")
        ax.plot(t, np.degrees(cols[f"meas_{joint}_rad"]), color=color, lw=1, ls="--", label=f"{joint} measured")
    ax.set_ylabel("joint angle (deg)")
    ax.legend(ncol=len(joints), fontsize=7, loc="upper right")

    ax = axes[2]
    ax.plot(t, cols["error_deg"], color="C3", lw=1)
    ax.axhline(360.0 / 4096, color="0.5", ls=":", lw=1, label="one servo tick (0.088°)")
    ax.set_ylabel("error (deg)")
    ax.set_xlabel("time (s); negative = approach from the present pose")
    ax.legend(fontsize=7, loc="upper right")
    for ax in axes:
        ax.axvline(0.0, color="0.7", lw=0.8)
        ax.grid(alpha=0.3)
    fig.suptitle(title or f"quatgimbal run: {Path(folder).name}")
    out = Path(folder) / "plot.png"
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out


def _plot_command(args) -> int:
    path = plot_run(Path(args.run_dir))
    print(f"plot: {path}")
    return 0


def register(sub) -> None:
    """Add ``plot`` to the subcommands ``sub``."""
    p = sub.add_parser("plot", help="plot a recorded run (writes RUN_DIR/plot.png)")
    p.add_argument("run_dir")
    p.set_defaults(func=_plot_command)
