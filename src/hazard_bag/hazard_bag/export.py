"""``hazard bag export``: a hazard bag's decoded numeric series as tidy CSV files or one NPZ.

    export(open_bag("bags/run"), "csv")          # -> bags/run/export/mass.csv, ...
    export(open_bag("run_0.mcap"), "npz", "out")  # -> out/run_0.npz

The series are those of :func:`hazard_bag.series.load_run` with every field topic: one row (CSV)
or one array element (NPZ) per recorded stamp, first copy of a stamp kept. Times are sim time
(s), positions map-frame metres, velocities m/s, mass in field units times s. Floats are
written as ``repr`` (the shortest text that parses back to the same float64), so a CSV reads
back bit for bit; NaN (a reading of an inoperative sensor) is written ``nan``.

CSV files (one per series, a header row, long/tidy format):

=====================  ======================================================================
``mass.csv``           t_s, sensor, mass, mode                  (``/diagnostics``)
``events.csv``         t_s, sensor, mode, mass                  (mode changes inside a step)
``positions.csv``      t_s, sensor, x_m, y_m, vx_mps, vy_mps    (``/<sensor>/odom``)
``commands.csv``       t_s, sensor, vx_mps, vy_mps              (``/<sensor>/cmd_vel``)
``readings.csv``       t_s, sensor, reading                     (``/<sensor>/measurement``)
``l2_error.csv``       t_s, error, estimate_norm, truth_norm    (``/observer/l2_error``)
``field_<name>.csv``   t_s, i, j, x_m, y_m, value; ``value`` at (x_nodes[i], y_nodes[j]),
                       rows by time, then j, then i (``plant``, ``estimate``, ``error``)
``scenario.yaml``      the scenario stored in the bag, if any
=====================  ======================================================================

The NPZ archive ``<bag name>.npz`` holds ``scenario_yaml``, ``policy``, ``bag``, ``damage``
(0-d strings), ``sensors`` (names); per sensor ``<s>/t``, ``<s>/mass``, ``<s>/mode``
(strings), ``<s>/m_thresh``, ``<s>/m_max``, ``<s>/events/t|mode|m``, ``<s>/pose_t``,
``<s>/x|y|vx|vy``, ``<s>/cmd_t``, ``<s>/cmd_vx|cmd_vy``, ``<s>/reading_t``, ``<s>/reading``;
``l2/t``, ``l2/error``, ``l2/estimate_norm``, ``l2/truth_norm``; per field
``fields/<name>/t`` (T,), ``x_nodes`` (nx,), ``y_nodes`` (ny,), ``values`` (T, ny, nx) with
``values[k, j, i]`` at (x_nodes[i], y_nodes[j]). ``np.load`` reads it without pickles.

A damaged bag (:attr:`~hazard_bag.reader.Bag.damage`: a truncated file, skipped chunks,
messages that do not decode, a recorder that joined late) exports what was recovered, and a
``damaged.txt`` note saying why and how much is written beside the data (its path is returned
with the others). A bag not recorded from the hazard graph raises ForeignBagError.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np

from hazard_bag.errors import BagError
from hazard_bag.reader import Bag, late_text
from hazard_bag.series import FieldSeries, RunSeries, load_run
from hazard_bag.writer import PROJECT_KEY
from hazard_core.arraytypes import FloatArray
from hazard_msgs_py.names import Topics

__all__ = ["FIELD_NAMES", "FORMATS", "NOTE_FILE", "default_out", "export", "field_name",
           "field_values_yx", "write_csv", "write_npz"]

FORMATS = ("csv", "npz")
NOTE_FILE = "damaged.txt"
FIELD_NAMES = {Topics.PLANT_FIELD: "plant", Topics.OBSERVER_ESTIMATE: "estimate",
               Topics.OBSERVER_ERROR: "error"}
"""Short name of each field topic: ``field_<name>.csv``, ``fields/<name>/...`` in the NPZ."""


def field_name(topic: str) -> str:
    """Short name of a field topic (:data:`FIELD_NAMES`, else the topic with ``/`` -> ``_``)."""
    return FIELD_NAMES.get(topic, topic.strip("/").replace("/", "_"))


def field_values_yx(f: FieldSeries) -> FloatArray:
    """The field's values as (T, ny, nx), ``[k, j, i]`` at (x_nodes[i], y_nodes[j]).

    :class:`~hazard_bag.series.FieldSeries` stacks :func:`hazard_msgs_py.codecs.decode_field`
    values, which are indexed ``[ix, iy]``, so its ``values`` are (T, nx, ny) (its docstring
    says (T, ny, nx)); this swaps the two grid axes (a view, no copy).
    """
    values = np.swapaxes(f.values, 1, 2)
    want = (len(f.t), len(f.y_nodes), len(f.x_nodes))
    if values.shape != want:
        raise ValueError(f"field {f.topic}: values of shape {f.values.shape} do not fit "
                         f"{len(f.t)} stamps on {len(f.x_nodes)} x {len(f.y_nodes)} nodes")
    return values


def default_out(bag: Bag) -> Path:
    """``<bag dir>/export`` for a bag directory, ``<stem>_export`` beside a bare .mcap file."""
    if bag.directory is not None:
        return bag.directory / "export"
    return bag.file.with_name(f"{bag.file.stem}_export")


def _bag_name(bag: Bag) -> str:
    return bag.directory.name if bag.directory is not None else bag.file.stem


def export(bag: Bag, fmt: str, out: str | Path | None = None) -> list[Path]:
    """Write ``bag``'s series as ``fmt`` (``csv`` or ``npz``) into directory ``out`` (created;
    default :func:`default_out`); return the written files.

    Raises:
        ValueError: ``fmt`` is not one of :data:`FORMATS`.
        ForeignBagError: the bag was not recorded from the hazard graph.
    """
    if fmt not in FORMATS:
        raise ValueError(f"export format {fmt!r}: allowed {', '.join(FORMATS)}")
    run = load_run(bag, fields=True)
    directory = Path(out) if out is not None else default_out(bag)
    directory.mkdir(parents=True, exist_ok=True)
    if fmt == "csv":
        paths = write_csv(run, directory)
    else:
        paths = [write_npz(run, directory / f"{_bag_name(bag)}.npz")]
    note = _damage_note(run)
    if note:
        path = directory / NOTE_FILE
        path.write_text(note)
        paths.append(path)
    return paths


def _damage_note(run: RunSeries) -> str:
    bag = run.bag
    lines = []
    if bag.damage:
        end = max((s.t[-1] for s in run.sensors.values() if len(s.t)), default=float("nan"))
        lines.append(f"{bag.file}: the file is damaged: {bag.damage}.")
        lines.append(f"{bag.recovered} messages were recovered (read in file order up to the "
                     f"damage); the series end at t = {end:.3f} s (sim time).")
    if bag.late_s > 0:
        lines.append(f"{bag.file}: {late_text(bag)}.")
    for topic, n in sorted(run.bad.items()):
        lines.append(f"{topic}: {n} messages did not decode and are left out.")
    return "\n".join(lines) + "\n" if lines else ""


# ---------------------------------------------------------------------------------------------
# CSV
# ---------------------------------------------------------------------------------------------


def _reprs(values: FloatArray) -> list[str]:
    return [repr(v) for v in np.asarray(values, dtype=float).tolist()]


def _write_rows(path: Path, header: Sequence[str], rows: Iterable[str]) -> Path:
    with open(path, "w", newline="") as fh:
        fh.write(",".join(header) + "\n")
        fh.writelines(rows)
    return path


def _sensor_rows(run: RunSeries, times: str, columns: Sequence[str]) -> list[str]:
    """One line per stamp of every sensor: t, sensor, then ``columns`` (float attributes)."""
    rows: list[str] = []
    for name, s in run.sensors.items():
        cols = [_reprs(getattr(s, times)), *(_reprs(getattr(s, c)) for c in columns)]
        rows.extend(f"{t},{name},{','.join(rest)}\n" for t, *rest in zip(*cols, strict=True))
    return rows


def write_csv(run: RunSeries, directory: Path) -> list[Path]:
    """The CSV files of the module docstring, in ``directory`` (which must exist)."""
    paths = []
    mass_rows = [f"{t!r},{name},{m!r},{mode}\n" for name, s in run.sensors.items()
                 for t, m, mode in zip(s.t.tolist(), s.mass.tolist(), s.mode, strict=True)]
    paths.append(_write_rows(directory / "mass.csv", ("t_s", "sensor", "mass", "mode"),
                             mass_rows))
    event_rows = [f"{float(e['t'])!r},{name},{e['mode']},{float(e['m'])!r}\n"
                  for name, s in run.sensors.items() for e in s.events]
    paths.append(_write_rows(directory / "events.csv", ("t_s", "sensor", "mode", "mass"),
                             event_rows))
    paths.append(_write_rows(directory / "positions.csv",
                             ("t_s", "sensor", "x_m", "y_m", "vx_mps", "vy_mps"),
                             _sensor_rows(run, "pose_t", ("x", "y", "vx", "vy"))))
    paths.append(_write_rows(directory / "commands.csv", ("t_s", "sensor", "vx_mps", "vy_mps"),
                             _sensor_rows(run, "cmd_t", ("cmd_vx", "cmd_vy"))))
    paths.append(_write_rows(directory / "readings.csv", ("t_s", "sensor", "reading"),
                             _sensor_rows(run, "reading_t", ("reading",))))
    l2_cols = [_reprs(a) for a in (run.l2_t, run.l2_error, run.l2_estimate, run.l2_truth)]
    paths.append(_write_rows(directory / "l2_error.csv",
                             ("t_s", "error", "estimate_norm", "truth_norm"),
                             (",".join(r) + "\n" for r in zip(*l2_cols, strict=True))))
    for topic, f in run.fields.items():
        paths.append(_write_field(directory / f"field_{field_name(topic)}.csv", f))
    scenario = run.bag.custom.get(f"{PROJECT_KEY}.scenario")
    if scenario:
        path = directory / "scenario.yaml"
        path.write_text(scenario)
        paths.append(path)
    return paths


def _write_field(path: Path, f: FieldSeries) -> Path:
    # The (i, j, x, y) part of a row is the same at every stamp: format it once.
    cells = [f"{i},{j},{x!r},{y!r}" for j, y in enumerate(f.y_nodes.tolist())
             for i, x in enumerate(f.x_nodes.tolist())]
    values = field_values_yx(f).reshape(len(f.t), -1).tolist()
    with open(path, "w", newline="") as fh:
        fh.write("t_s,i,j,x_m,y_m,value\n")
        for t, row in zip(f.t.tolist(), values, strict=True):
            fh.write("".join([f"{t!r},{c},{v!r}\n" for c, v in zip(cells, row, strict=True)]))
    return path


# ---------------------------------------------------------------------------------------------
# NPZ
# ---------------------------------------------------------------------------------------------


_RESERVED = ("l2", "fields")


def _strings(values: Sequence[str]) -> np.ndarray:
    return np.array(list(values), dtype=str) if values else np.zeros(0, dtype="<U1")


def write_npz(run: RunSeries, path: Path) -> Path:
    """The NPZ archive of the module docstring at ``path`` (uncompressed, for speed)."""
    bag = run.bag
    arrays: dict[str, np.ndarray] = {
        "scenario_yaml": np.array(bag.custom.get(f"{PROJECT_KEY}.scenario", "")),
        "policy": np.array(run.policy),
        "bag": np.array(str(bag.file)),
        "damage": np.array(bag.damage or ""),
        "sensors": _strings(list(run.sensors)),
        "l2/t": run.l2_t, "l2/error": run.l2_error,
        "l2/estimate_norm": run.l2_estimate, "l2/truth_norm": run.l2_truth,
    }
    for name, s in run.sensors.items():
        if name in _RESERVED:
            raise BagError(f"{bag.file}: sensor name {name!r} is an NPZ group name "
                           f"({', '.join(_RESERVED)}); export it as csv")
        arrays.update({
            f"{name}/t": s.t, f"{name}/mass": s.mass, f"{name}/mode": _strings(s.mode),
            f"{name}/m_thresh": np.array(s.m_thresh), f"{name}/m_max": np.array(s.m_max),
            f"{name}/events/t": np.array([float(e["t"]) for e in s.events], dtype=float),
            f"{name}/events/mode": _strings([str(e["mode"]) for e in s.events]),
            f"{name}/events/m": np.array([float(e["m"]) for e in s.events], dtype=float),
            f"{name}/pose_t": s.pose_t, f"{name}/x": s.x, f"{name}/y": s.y,
            f"{name}/vx": s.vx, f"{name}/vy": s.vy,
            f"{name}/cmd_t": s.cmd_t, f"{name}/cmd_vx": s.cmd_vx, f"{name}/cmd_vy": s.cmd_vy,
            f"{name}/reading_t": s.reading_t, f"{name}/reading": s.reading,
        })
    for topic, f in run.fields.items():
        key = f"fields/{field_name(topic)}"
        arrays.update({f"{key}/t": f.t, f"{key}/x_nodes": f.x_nodes,
                       f"{key}/y_nodes": f.y_nodes,
                       f"{key}/values": np.ascontiguousarray(field_values_yx(f))})
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)  # type: ignore[arg-type]
    return path
