"""Maneuvers: phase machines giving reference body rates, and success criteria."""

from pilotclone.maneuvers.split_s import ManeuverVerdict, SplitS, SplitSCriteria, assess_split_s

__all__ = ["ManeuverVerdict", "SplitS", "SplitSCriteria", "assess_split_s"]
