"""Evaluation layer: metrics, figures, reports."""
