"""Maneuvers: phase machines giving reference body rates, a phase tracker of flown states,
and success criteria."""

from pilotclone.maneuvers.split_s import (
    TRACK_PHASES,
    ManeuverVerdict,
    SplitS,
    SplitSCriteria,
    SplitSTrack,
    assess_split_s,
    body_z_down,
    track_split_s,
)

__all__ = [
    "TRACK_PHASES",
    "ManeuverVerdict",
    "SplitS",
    "SplitSCriteria",
    "SplitSTrack",
    "assess_split_s",
    "body_z_down",
    "track_split_s",
]
