"""Evaluation layer: metrics, figures, reports.

Reports and their text summaries are in :mod:`~pilotclone.evaluate.summary` (exported here);
flights over trim points (the expert, a policy against the expert) in
:mod:`~pilotclone.evaluate.runs`; closed-loop metrics in
:mod:`~pilotclone.evaluate.closed_loop` and figures in :mod:`~pilotclone.evaluate.plots`
(imported on their own: they need torch and matplotlib).
"""

from pilotclone.evaluate.summary import (
    expert_report,
    format_expert_summary,
    format_mse,
    format_policy_summary,
)

__all__ = ["expert_report", "format_expert_summary", "format_mse", "format_policy_summary"]
