"""``pilotclone run``: every stage, from demonstrations to the report, from one validated
TOML configuration, into one run folder (``docs/pipeline.md``).

* :mod:`~pilotclone.pipeline.config` — the typed configuration, its profiles (``quick``,
  ``thesis``), validation and the TOML written beside the results;
* :mod:`~pilotclone.pipeline.stages` — the stages as a list of small objects (the extension
  point for new stages);
* :mod:`~pilotclone.pipeline.runner` — stamps, skipping, recomputing and resuming.

Nothing heavy is imported here: torch and matplotlib load in the stage that needs them.
"""

from __future__ import annotations

from pilotclone.pipeline.config import (
    PROFILES,
    ConfigError,
    PipelineConfig,
    load_config,
    to_toml,
)
from pilotclone.pipeline.runner import PipelineError, PipelineResult, Reporter, run_pipeline
from pilotclone.pipeline.stages import STAGES, Stage, StageContext

__all__ = [
    "PROFILES",
    "STAGES",
    "ConfigError",
    "PipelineConfig",
    "PipelineError",
    "PipelineResult",
    "Reporter",
    "Stage",
    "StageContext",
    "load_config",
    "run_pipeline",
    "to_toml",
]
