"""Tacview ACMI 2.2 text recordings of flown trajectories, several aircraft in one file.

What is written (Tacview, *Technical Reference: ACMI flight recordings 2.2*)::

    FileType=text/acmi/tacview
    FileVersion=2.2
    0,ReferenceTime=2024-06-21T19:00:00Z
    0,ReferenceLongitude=-123.0
    0,ReferenceLatitude=37.5
    0,DataSource=pilotclone
    0,Title=...
    #0
    1,T=0.0000000|0.0000000|4572.00|0.00|1.08|0.00,Name=F-16C,Type=Air+FixedWing,Color=Blue,Pilot=expert,CallSign=750/15000,TAS=228.6,AOA=1.08
    2,T=...,Name=F-16C,Type=Air+FixedWing,Color=Red,Pilot=policy,...
    #0.04
    1,T=...,TAS=...,AOA=...
    ...
    -2

* A line ``#t`` starts the frame at ``t`` seconds after ``ReferenceTime``; the lines after it
  set properties of objects (ids in hexadecimal, 0 is the recording itself) at that time.
* ``T=Lon|Lat|Alt|Roll|Pitch|Yaw``: longitude and latitude in degrees *relative to*
  ``ReferenceLongitude``/``ReferenceLatitude`` (Tacview adds them back; it keeps the numbers
  short), altitude in metres above sea level, roll right positive, pitch up positive, yaw
  clockwise from true north, degrees. Positions come from the model's flat-earth frame by
  :func:`~pilotclone.interop.geodetic.local_to_geodetic` around a :class:`~pilotclone.interop.
  geodetic.GeoOrigin`; roll, pitch and yaw are the model's Euler angles phi, theta, psi
  (yaw in 0..360).
* ``Name`` (the aircraft type Tacview draws), ``Type``, ``Color``, ``Pilot`` (who flew) and
  ``CallSign`` (the trim point) are written once, on an object's first line; ``TAS`` (true
  airspeed, m/s) and ``AOA`` (angle of attack, deg) every frame.
* ``-id`` removes an object: at its first sample that is not finite (a run that departed or
  diverged) or after its last one.

:func:`parse_acmi` reads such text back (header, global properties, frames, objects), for
the tests and for a reader that wants to check a file without Tacview.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, replace
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from pilotclone.aircraft.base import N_STATES, Array
from pilotclone.atomic import write_text_atomic
from pilotclone.errors import PilotcloneError
from pilotclone.interop.geodetic import FT_TO_M, GeoOrigin, local_to_geodetic

FILE_TYPE = "text/acmi/tacview"
FILE_VERSION = "2.2"
#: The recording's default start: noon Pacific daylight time on the June solstice (daylight
#: over the default reference point); a fixed value so that an export is reproducible.
DEFAULT_REFERENCE_TIME = datetime(2024, 6, 21, 19, 0, 0, tzinfo=UTC)
#: Colours Tacview knows by name (its palette; others are refused).
COLORS = ("Red", "Orange", "Yellow", "Green", "Cyan", "Blue", "Violet")
#: The colour of the expert, and those given in turn to the other pilots of a file set.
EXPERT_COLOR = "Blue"
OTHER_COLORS = ("Red", "Orange", "Green", "Violet", "Yellow", "Cyan")
#: Tacview's object type of an airplane.
AIRPLANE_TYPE = "Air+FixedWing"
#: Tacview's name of the aircraft each of our models is (it picks the 3-D model by name).
TACVIEW_NAMES = {"f16": "F-16C"}

# state columns used (indices into STATE_NAMES order)
_VT, _ALPHA, _PHI, _THETA, _PSI, _PN, _PE, _H = 0, 1, 3, 4, 5, 9, 10, 11
_USED = [_VT, _ALPHA, _PHI, _THETA, _PSI, _PN, _PE, _H]
_FPS_TO_MPS = FT_TO_M


class AcmiError(PilotcloneError, ValueError):
    """A track that cannot be written, or text that is not an ACMI 2.2 recording."""


def tacview_name(aircraft: str) -> str:
    """The name Tacview knows ``aircraft`` by (``f16`` -> ``F-16C``; others unchanged)."""
    key = aircraft.strip().lower()
    for ours, theirs in TACVIEW_NAMES.items():
        if key == ours or key.endswith(":" + ours):  # jsbsim:f16 is an F-16 too
            return theirs
    return aircraft


@dataclass(frozen=True)
class AcmiTrack:
    """One aircraft's flight for a recording.

    ``time_s`` (T,) strictly increasing sample times, s; ``states`` (T, 13) in
    :data:`~pilotclone.aircraft.base.STATE_NAMES` order and units (NaN rows where the run had
    ended); ``pilot`` who flew (Tacview's ``Pilot``), ``callsign`` what tells runs apart (the
    trim point), ``name`` the aircraft type Tacview draws, ``color`` one of :data:`COLORS`.
    """

    time_s: Array
    states: Array
    pilot: str
    callsign: str = ""
    name: str = "F-16C"
    color: str = EXPERT_COLOR

    def __post_init__(self) -> None:
        t = np.array(self.time_s, dtype=np.float64)
        x = np.array(self.states, dtype=np.float64)
        if t.ndim != 1 or t.size == 0 or not np.isfinite(t).all():
            raise AcmiError(f"AcmiTrack.time_s must be a finite (T,) array, got shape {t.shape}")
        if t.size > 1 and not np.all(np.diff(t) > 0):
            raise AcmiError("AcmiTrack.time_s must be strictly increasing")
        if x.shape != (t.size, N_STATES):
            raise AcmiError(
                f"AcmiTrack.states must have shape ({t.size}, {N_STATES}), got {x.shape}"
            )
        if self.color not in COLORS:
            raise AcmiError(f"unknown Tacview colour {self.color!r}; valid: {', '.join(COLORS)}")
        t.setflags(write=False)
        x.setflags(write=False)
        object.__setattr__(self, "time_s", t)
        object.__setattr__(self, "states", x)


def tracks_from_trajectory(
    traj: Any,
    *,
    pilot: str | None = None,
    color: str | None = None,
    callsigns: Sequence[str] | None = None,
) -> list[AcmiTrack]:
    """One track per run of a :class:`~pilotclone.sim.trajectory.Trajectory`.

    ``pilot`` defaults to the trajectory's pilot names (joined by ``+`` when several flew),
    ``color`` to :data:`EXPERT_COLOR` for the expert and red otherwise, ``callsigns`` to each
    run's trim point ``SPEED/ALTITUDE`` (ft/s, ft) from ``traj.meta``.
    """
    who = pilot or "+".join(traj.pilot_names)
    col = color or default_colors([who])[0]
    trims = traj.meta.get("trim_points") or []
    b = traj.batch_size
    if callsigns is None:
        callsigns = [
            trim_callsign(trims[i]["speed_fps"], trims[i]["altitude_ft"])
            if i < len(trims)
            else f"run {i}"
            for i in range(b)
        ]
    if len(callsigns) != b:
        raise AcmiError(f"{len(callsigns)} call signs for {b} runs")
    name = tacview_name(str(traj.meta.get("aircraft", "f16")))
    return [AcmiTrack(traj.time_s, traj.states[i], who, callsigns[i], name, col) for i in range(b)]


def default_colors(pilots: Sequence[str]) -> list[str]:
    """A colour per pilot: :data:`EXPERT_COLOR` for ``expert``, the others
    :data:`OTHER_COLORS` in turn."""
    out, k = [], 0
    for p in pilots:
        if p == "expert":
            out.append(EXPERT_COLOR)
        else:
            out.append(OTHER_COLORS[k % len(OTHER_COLORS)])
            k += 1
    return out


def trim_callsign(speed_fps: float, altitude_ft: float) -> str:
    """``"750/15000"``: a run's trim point (speed ft/s / altitude ft) as its call sign."""
    return f"{speed_fps:g}/{altitude_ft:g}"


def _escape(value: str) -> str:
    """A text property value as ACMI writes it: commas escaped, no line breaks."""
    return re.sub(r"[\r\n]+", " ", value).replace(",", "\\,")


def _time_key(t: float) -> str:
    s = f"{t:.3f}".rstrip("0").rstrip(".")
    return "0" if s in ("", "-0") else s


def _track_lines(
    oid: int, track: AcmiTrack, origin: GeoOrigin
) -> tuple[list[tuple[float, str]], float | None]:
    """Each finite sample's line (time, text) and the time the object goes (None: never)."""
    x = track.states
    ok = np.isfinite(x[:, _USED]).all(axis=1)
    lat, lon, alt = local_to_geodetic(x[:, _PN], x[:, _PE], x[:, _H], origin)
    # rounded as written, + 0.0 so that a rounded -0 prints as 0
    dlon = np.round(lon - origin.longitude_deg, 7) + 0.0
    dlat = np.round(lat - origin.latitude_deg, 7) + 0.0
    alt = np.round(alt, 2) + 0.0
    deg = np.round(np.degrees(x[:, [_PHI, _THETA, _PSI, _ALPHA]]), 2) + 0.0
    yaw = np.round(np.mod(deg[:, 2], 360.0), 2) % 360.0 + 0.0
    tas = np.round(x[:, _VT] * _FPS_TO_MPS, 1) + 0.0
    static = (
        f",Name={_escape(track.name)},Type={AIRPLANE_TYPE},Color={track.color}"
        f",Pilot={_escape(track.pilot)}"
        + (f",CallSign={_escape(track.callsign)}" if track.callsign else "")
    )
    hid = f"{oid:x}"
    lines: list[tuple[float, str]] = []
    first = True
    end: float | None = None
    last = -1
    for i in np.flatnonzero(ok):
        if last >= 0 and i != last + 1:
            break  # a run that ended does not come back (its later samples stay NaN)
        line = (
            f"{hid},T={dlon[i]:.7f}|{dlat[i]:.7f}|{alt[i]:.2f}|{deg[i, 0]:.2f}|{deg[i, 1]:.2f}"
            f"|{yaw[i]:.2f}"
        )
        if first:
            line += static
            first = False
        lines.append((float(track.time_s[i]), f"{line},TAS={tas[i]:.1f},AOA={deg[i, 3]:.2f}"))
        last = int(i)
    if last >= 0 and last + 1 < track.time_s.size:
        end = float(track.time_s[last + 1])
    return lines, end


def acmi_text(
    tracks: Sequence[AcmiTrack],
    *,
    origin: GeoOrigin | None = None,
    reference_time: datetime | None = None,
    title: str | None = None,
) -> str:
    """The ACMI 2.2 text of ``tracks`` (object ids 1, 2, ... in order), frames in time order."""
    if not tracks:
        raise AcmiError("an ACMI recording needs at least one track")
    origin = origin or GeoOrigin()
    ref = reference_time or DEFAULT_REFERENCE_TIME
    if ref.tzinfo is None:
        raise AcmiError("the reference time must carry a time zone (UTC)")
    stamp = ref.astimezone(UTC).strftime("%Y-%m-%dT%H:%M:%S") + "Z"
    head = [
        f"FileType={FILE_TYPE}",
        f"FileVersion={FILE_VERSION}",
        f"0,ReferenceTime={stamp}",
        f"0,ReferenceLongitude={origin.longitude_deg!r}",
        f"0,ReferenceLatitude={origin.latitude_deg!r}",
        "0,DataSource=pilotclone",
    ]
    if title:
        head.append(f"0,Title={_escape(title)}")
    frames: dict[str, list[str]] = {}
    times: dict[str, float] = {}
    for oid, track in enumerate(tracks, start=1):
        lines, end = _track_lines(oid, track, origin)
        if end is not None:
            lines.append((end, f"-{oid:x}"))
        for t, line in lines:
            key = _time_key(t)
            frames.setdefault(key, []).append(line)
            times.setdefault(key, t)
    body = []
    for key in sorted(frames, key=times.__getitem__):
        body.append(f"#{key}")
        body.extend(frames[key])
    return "\n".join([*head, *body]) + "\n"


def write_acmi(
    path: str | Path,
    tracks: Sequence[AcmiTrack],
    *,
    origin: GeoOrigin | None = None,
    reference_time: datetime | None = None,
    title: str | None = None,
) -> Path:
    """Write :func:`acmi_text` of ``tracks`` to ``path`` atomically (UTF-8); returns it."""
    text = acmi_text(tracks, origin=origin, reference_time=reference_time, title=title)
    return write_text_atomic(path, text)


# --- trajectory files ---------------------------------------------------------------------

#: The columns an export reads from a trajectory file (the others are not needed).
REQUIRED_COLUMNS = (
    "run_id", "time_s", "vt_fps", "alpha_rad", "phi_rad", "theta_rad", "psi_rad", "pn_ft",
    "pe_ft", "h_ft",
)  # fmt: skip
_TRIM_COLUMNS = ("trim_speed_fps", "trim_altitude_ft")
#: How close (ft/s, ft) a run's trim point must be to the one asked for.
TRIM_TOLERANCE = 0.5


class TrajectorySelectionError(PilotcloneError, ValueError):
    """Runs asked for that a trajectory file does not hold."""


@dataclass(frozen=True)
class RunSelection:
    """Which runs of a trajectory file to export: ``run_ids`` (the file's ``run_id``), or
    the run flown from the trim point ``trim`` = (speed ft/s, altitude ft); all when
    neither is given. A demonstration file and an evaluation save number their runs
    differently; a trim point picks the same flight out of both."""

    run_ids: tuple[int, ...] | None = None
    trim: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        if self.run_ids is not None and self.trim is not None:
            raise TrajectorySelectionError("select runs by run id or by trim point, not both")


def tracks_from_file(
    path: str | Path,
    *,
    select: RunSelection | None = None,
    pilot: str | None = None,
    color: str | None = None,
) -> list[AcmiTrack]:
    """The runs of a trajectory file written by pilotclone (``pilotclone demos``,
    ``evaluate --save``, ``simulate``, a DAgger round) as tracks, in run order.

    ``pilot`` names who flew (default: the file's ``pilot`` column, the names in order of
    appearance joined by ``+``, e.g. ``policy+expert`` for a gated round; the file's stem
    when it has none); ``color`` defaults to :func:`default_colors` of it. A file without
    the :data:`REQUIRED_COLUMNS` raises :class:`~pilotclone.data.files.DatasetFileError`
    naming the missing ones; runs it does not hold, :class:`TrajectorySelectionError`
    naming those it does.
    """
    from pilotclone.data.files import STATE_COLUMNS, DatasetFileError, read_trajectory_table

    path = Path(path)
    if path.is_dir():
        raise DatasetFileError(
            f"{path} is a folder; give a trajectory file such as {path}/demos/demos.parquet "
            f"or {path}/thesis56_policy.parquet"
        )
    table, meta = read_trajectory_table(path)
    missing = [c for c in REQUIRED_COLUMNS if c not in table.column_names]
    if missing:
        raise DatasetFileError(
            f"{path}: missing columns {', '.join(missing)}; an ACMI export needs "
            f"{', '.join(REQUIRED_COLUMNS)} (as pilotclone demos, evaluate --save and simulate "
            "write them)"
        )
    sel = select or RunSelection()
    run = table.column("run_id").to_numpy().astype(np.int64)
    has_trim = all(c in table.column_names for c in _TRIM_COLUMNS)
    keep = np.ones(run.size, dtype=bool)
    if sel.run_ids is not None:
        have = np.unique(run)
        absent = sorted(set(sel.run_ids) - set(have.tolist()))
        if absent:
            raise TrajectorySelectionError(
                f"{path}: no run {', '.join(map(str, absent))}; its runs are "
                f"{_listing(have.tolist())}"
            )
        keep = np.isin(run, sel.run_ids)
    elif sel.trim is not None:
        if not has_trim:
            raise TrajectorySelectionError(
                f"{path}: no {' and '.join(_TRIM_COLUMNS)} columns to pick a trim point by; "
                "select runs by run id"
            )
        sp = table.column(_TRIM_COLUMNS[0]).to_numpy()
        al = table.column(_TRIM_COLUMNS[1]).to_numpy()
        keep = (np.abs(sp - sel.trim[0]) <= TRIM_TOLERANCE) & (
            np.abs(al - sel.trim[1]) <= TRIM_TOLERANCE
        )
        if not keep.any():
            pts = sorted({(float(a), float(b)) for a, b in zip(sp, al)})
            raise TrajectorySelectionError(
                f"{path}: no run from the trim point {trim_callsign(*sel.trim)} (ft/s / ft); "
                f"its trim points are {_listing([trim_callsign(*p) for p in pts])}"
            )
    idx = np.flatnonzero(keep)
    t_all = table.column("time_s").to_numpy()
    idx = idx[np.lexsort((t_all[idx], run[idx]))]
    cols = table.column_names
    states = np.full((idx.size, N_STATES), np.nan)
    for j, name in enumerate(STATE_COLUMNS):
        if name in cols:
            states[:, j] = table.column(name).to_numpy()[idx]
    if pilot is None:
        pilot = path.stem
        if "pilot" in cols:
            names = table.column("pilot").to_numpy(zero_copy_only=False)[idx]
            _, first = np.unique(names, return_index=True)
            pilot = "+".join(str(names[i]) for i in sorted(first))
    color = color or default_colors([pilot])[0]
    run_meta = meta.get("meta") or {}
    aircraft = run_meta.get("aircraft") or (meta.get("spec") or {}).get("aircraft") or "f16"
    r = run[idx]
    starts = np.flatnonzero(np.r_[True, r[1:] != r[:-1]])
    ends = np.r_[starts[1:], r.size]
    tracks = []
    for a, b in zip(starts, ends):
        if has_trim:
            rows = idx[a]
            call = trim_callsign(
                float(table.column(_TRIM_COLUMNS[0])[rows].as_py()),
                float(table.column(_TRIM_COLUMNS[1])[rows].as_py()),
            )
        else:
            call = f"run {int(r[a])}"
        tracks.append(
            AcmiTrack(t_all[idx[a:b]], states[a:b], pilot, call, tacview_name(str(aircraft)), color)
        )
    return tracks


def _listing(items: Sequence[object], most: int = 20) -> str:
    shown = ", ".join(map(str, items[:most]))
    return shown + (f" ... ({len(items)} in all)" if len(items) > most else "")


@dataclass(frozen=True)
class AcmiExport:
    """What :func:`export_acmi` wrote: the file and its tracks (pilot, call sign, colour,
    samples each)."""

    path: Path
    tracks: list[dict[str, Any]]

    def to_dict(self) -> dict[str, Any]:
        return {"path": str(self.path), "n_aircraft": len(self.tracks), "tracks": self.tracks}


def export_acmi(
    paths: Sequence[str | Path],
    out: str | Path,
    *,
    select: RunSelection | None = None,
    pilots: Sequence[str] | None = None,
    colors: Sequence[str] | None = None,
    origin: GeoOrigin | None = None,
    reference_time: datetime | None = None,
    title: str | None = None,
) -> AcmiExport:
    """Write the runs ``select`` picks out of every trajectory file of ``paths`` into one
    ACMI recording ``out``: the expert's and a learned pilot's flights from the same trim
    point side by side, each file a pilot with its own name and colour (``pilots``,
    ``colors``: one per file, or None for the defaults)."""
    if not paths:
        raise AcmiError("give at least one trajectory file")
    for what, given in (("pilot names", pilots), ("colours", colors)):
        if given is not None and len(given) != len(paths):
            raise AcmiError(f"{len(given)} {what} for {len(paths)} files: give one per file")
    tracks: list[AcmiTrack] = []
    auto = 0
    for k, p in enumerate(paths):
        pilot = pilots[k] if pilots else None
        file_tracks = tracks_from_file(p, select=select, pilot=pilot)
        if not file_tracks:
            raise AcmiError(f"{p}: holds no runs")
        if colors:
            col = colors[k]
        elif file_tracks[0].pilot == "expert":
            col = EXPERT_COLOR
        else:
            col = OTHER_COLORS[auto % len(OTHER_COLORS)]
            auto += 1
        tracks += [replace(t, color=col) for t in file_tracks]
    write_acmi(out, tracks, origin=origin, reference_time=reference_time, title=title)
    return AcmiExport(Path(out), track_summary(tracks))


# --- reading -----------------------------------------------------------------------------


@dataclass
class AcmiObject:
    """One object of a parsed recording: its properties as last set, and every ``T`` it was
    given, as (frame time s, absolute longitude deg, latitude deg, altitude m, roll, pitch,
    yaw deg) rows."""

    id: str
    properties: dict[str, str] = field(default_factory=dict)
    samples: list[tuple[float, ...]] = field(default_factory=list)
    removed_at: float | None = None

    def array(self) -> Array:
        """The ``T`` samples as a (n, 7) array."""
        return np.array(self.samples, dtype=np.float64).reshape(-1, 7)


@dataclass
class AcmiRecording:
    """A parsed ACMI text file: its header, the global object's properties, the frame
    times in order and the objects by id."""

    header: dict[str, str]
    globals: dict[str, str]
    frame_times: list[float]
    objects: dict[str, AcmiObject]


def _split_props(text: str) -> list[tuple[str, str]]:
    """``a=1,b=x\\,y`` -> [("a", "1"), ("b", "x,y")]: ACMI's escaped commas kept in values."""
    parts = re.split(r"(?<!\\),", text)
    out = []
    for p in parts:
        if "=" not in p:
            raise AcmiError(f"property {p!r} has no '='")
        k, v = p.split("=", 1)
        out.append((k, v.replace("\\,", ",")))
    return out


def parse_acmi(text: str) -> AcmiRecording:
    """Parse ACMI 2.x text: the two header lines, ``0,`` global properties, ``#t`` frames,
    ``id,prop=value,...`` object lines (``T`` with 3, 6 or 9 fields, blank fields keeping the
    previous value) and ``-id`` removals. Raises :class:`AcmiError` naming the line of
    anything it cannot read."""
    lines = text.lstrip("\ufeff").splitlines()
    header: dict[str, str] = {}
    for i, want in enumerate(("FileType", "FileVersion")):
        if i >= len(lines) or not lines[i].startswith(want + "="):
            raise AcmiError(f"line {i + 1}: expected the header {want}=..., got {lines[i : i + 1]}")
        header[want] = lines[i].split("=", 1)[1].strip()
    if header["FileType"] != FILE_TYPE:
        raise AcmiError(f"FileType {header['FileType']!r}; an ACMI text file has {FILE_TYPE}")
    if not header["FileVersion"].startswith("2."):
        raise AcmiError(f"FileVersion {header['FileVersion']!r}; this reader reads 2.x")
    glob: dict[str, str] = {}
    frames: list[float] = []
    objects: dict[str, AcmiObject] = {}
    t = 0.0
    for n, raw in enumerate(lines[2:], start=3):
        line = raw.strip()
        if not line or line.startswith("//"):
            continue
        try:
            if line.startswith("#"):
                t = float(line[1:])
                frames.append(t)
                continue
            if line.startswith("-"):
                objects.setdefault(line[1:], AcmiObject(line[1:])).removed_at = t
                continue
            oid, _, rest = line.partition(",")
            int(oid, 16)  # ids are hexadecimal
            props = _split_props(rest)
        except (ValueError, AcmiError) as e:
            raise AcmiError(f"line {n}: cannot read {raw!r} ({e})") from None
        if oid == "0":
            glob.update(props)
            continue
        obj = objects.setdefault(oid, AcmiObject(oid))
        for k, v in props:
            if k == "T":
                _add_transform(obj, t, v, glob, n)
            else:
                obj.properties[k] = v
    return AcmiRecording(header, glob, frames, objects)


def _add_transform(obj: AcmiObject, t: float, value: str, glob: dict[str, str], n: int) -> None:
    fields = value.split("|")
    if len(fields) not in (3, 5, 6, 9):
        raise AcmiError(f"line {n}: T has {len(fields)} fields; expected 3, 5, 6 or 9")
    if len(fields) == 5:  # Lon|Lat|Alt|U|V: no attitude
        fields = fields[:3]
    prev = obj.samples[-1][1:] if obj.samples else (math.nan,) * 6
    ref = (float(glob.get("ReferenceLongitude", 0.0)), float(glob.get("ReferenceLatitude", 0.0)))
    vals = []
    for j in range(6):
        f = fields[j] if j < len(fields) else ""
        if f == "":  # a blank field keeps the previous value
            vals.append(prev[j])
            continue
        try:
            vals.append(float(f) + (ref[j] if j < 2 else 0.0))
        except ValueError:
            raise AcmiError(f"line {n}: T field {j + 1} {f!r} is not a number") from None
    obj.samples.append((t, *vals))


def read_acmi(path: str | Path) -> AcmiRecording:
    """:func:`parse_acmi` of a file."""
    return parse_acmi(Path(path).read_text(encoding="utf-8"))


def track_summary(tracks: Iterable[AcmiTrack]) -> list[dict[str, Any]]:
    """What each track is, for a command's report: pilot, call sign, colour, samples."""
    return [
        {
            "pilot": tr.pilot,
            "callsign": tr.callsign,
            "color": tr.color,
            "samples": int(np.isfinite(tr.states[:, _USED]).all(axis=1).sum()),
        }
        for tr in tracks
    ]
