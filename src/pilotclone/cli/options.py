"""Option types shared by the commands, declared once.

Each is an ``Annotated`` alias a command uses as a parameter's type, with its default in the
signature::

    def demos(aircraft: Aircraft = "f16", xcg: Xcg = 0.35, as_json: AsJson = False): ...

Where commands spell an option's help differently, each spelling is its own alias (named for
the command that uses it), so that ``--help`` reads as it always has.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

# --- what is flown -----------------------------------------------------------------------

Aircraft = Annotated[
    str, typer.Option(help="Aircraft: f16, or jsbsim:NAME[:surface] (a jsbsim package aircraft).")
]
Xcg = Annotated[float, typer.Option(help="Centre of gravity, fraction of chord.")]
XcgEvaluate = Annotated[float, typer.Option(help="Centre of gravity.")]
Maneuver = Annotated[str, typer.Option(help="Maneuver: split-s.")]
ExpertMode = Annotated[str, typer.Option(help="guided (attitude feedback) or replay (rates).")]
ExpertModeEvaluate = Annotated[str, typer.Option(help="Expert mode: guided or replay.")]
Rates = Annotated[Path | None, typer.Option(help="Replay rate CSV: time_s,p_dps,q_dps,r_dps.")]
RatesEvaluate = Annotated[Path | None, typer.Option(help="Replay rate CSV.")]
AllowContextMismatch = Annotated[
    bool,
    typer.Option(
        "--allow-context-mismatch",
        help="Fly the policy even where its recorded flight context (aircraft, xcg, sample "
        "period, control mode, expert) differs from the one asked (the differences are warned).",
    ),
]

# --- trim points: a named grid, or speeds x altitudes (pilotclone.sim.grids.resolve_points) ---

Grid = Annotated[
    str | None,
    typer.Option(help="Grid: thesis56, thesis147, heldout72, or random:N[:SEED] (seeded points)."),
]
GridEvaluate = Annotated[
    str | None, typer.Option(help="Grid: a name, or random:N[:SEED] (seeded points).")
]
GridBench = Annotated[str, typer.Option(help="Named grid.")]
Speeds = Annotated[str | None, typer.Option(help="Speeds ft/s (list or start:stop:step).")]
SpeedsEvaluate = Annotated[str | None, typer.Option(help="Speeds ft/s.")]
Altitudes = Annotated[str | None, typer.Option(help="Altitudes ft (list or range).")]
AltitudesEvaluate = Annotated[str | None, typer.Option(help="Altitudes ft.")]
TrimSpeeds = Annotated[str, typer.Option(help="Trim speeds, ft/s: list or start:stop:step.")]
TrimAltitudes = Annotated[str, typer.Option(help="Trim altitudes, ft.")]

# --- files and folders -------------------------------------------------------------------

OutSimulate = Annotated[
    Path, typer.Option(help="Output folder for trajectory.parquet and the figure.")
]
OutDemos = Annotated[Path, typer.Option(help="Run folder; the dataset goes to OUT/demos/.")]
OutTrain = Annotated[Path, typer.Option(help="Training run folder to write.")]
DemosRun = Annotated[Path, typer.Option(help="Run folder with demos/ (from `pilotclone demos`).")]
AllowUnsealed = Annotated[
    bool,
    typer.Option(
        help="Read demonstrations whose manifest lacks the data file's size and hash (its "
        "seal), with a warning: the data cannot be verified."
    ),
]
Policy = Annotated[Path | None, typer.Option(help="Checkpoint, or a training run folder.")]
PolicyBench = Annotated[Path | None, typer.Option(help="Use this checkpoint, train none.")]
Save = Annotated[Path | None, typer.Option(help="Write flown runs (Parquet) and figures here.")]

# --- how -------------------------------------------------------------------------------

AsJson = Annotated[bool, typer.Option("--json", help="Print JSON.")]
Workers = Annotated[int, typer.Option(help="Processes to fly the grid with.")]
Seed = Annotated[int, typer.Option(help="Seed of initialisation and shuffling.")]
Features = Annotated[
    str,
    typer.Option(help="Feature set: thesis18, invariant20, dcm24, dcm20 or dcm21 (dcm20 + Mach)."),
]
