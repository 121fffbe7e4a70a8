"""The configuration of ``pilotclone run``: typed sections with defaults, read from TOML and
validated before anything is written.

A configuration is a :class:`PipelineConfig`: one frozen dataclass per TOML table
(``[aircraft]``, ``[demos]``, ``[train]``, ``[critical]``, ``[dagger]``, ``[baselines]``,
``[evaluate]``, ``[robustness]``, ``[report]``). Every field carries its TOML type, and
where it has one its valid range or its valid names (:func:`option`); :func:`from_dict`
checks a parsed TOML document against them and raises :class:`ConfigError` naming the key
and what would have been valid: an unknown table or key (with the valid keys), a wrong type
(with the expected type), an out-of-range value (with the range), an unknown name (with the
valid names). Names the project registers elsewhere (grids, feature sets, disturbances,
aircraft) are checked with the project's own parsers.

Profiles are TOML files shipped in the package (``pipeline/profiles/*.toml``, see
:data:`PROFILES`); a ``--config FILE`` is read over the profile and ``--set KEY=VALUE`` over
both (:func:`load_config`). :func:`to_toml` writes the fully resolved configuration, every key
with its value, in a form :func:`load_config` reads back to the same configuration.

The ``docs/pipeline.md`` table of keys is this module's; a test holds the two equal.
"""

from __future__ import annotations

import hashlib
import json
import math
import tomllib
import types
import typing
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, fields, replace
from importlib import resources
from pathlib import Path
from typing import Any

from pilotclone.errors import PilotcloneError

#: The built-in profiles: name -> TOML file in ``pilotclone/pipeline/profiles``.
PROFILES: dict[str, str] = {
    "quick": "quick.toml",
    "thesis": "thesis.toml",
    "ensemble": "ensemble.toml",
    "dart": "dart.toml",
    "limit-dart": "limit-dart.toml",
    "robust": "robust.toml",
    "tcn": "tcn.toml",
}
#: Largest seed accepted (numpy and torch seeds are 32-bit here).
MAX_SEED = 2**31 - 1


class ConfigError(PilotcloneError, ValueError):
    """A pipeline configuration that cannot be used; the message names the key (or file)
    and what is valid."""


class _RegisteredMethods(Sequence[str]):
    """The DAgger methods' names, read from the loop's registry when asked (a method added
    with :func:`pilotclone.learn.dagger.register_method` is a valid ``dagger.method``)."""

    def _names(self) -> tuple[str, ...]:
        from pilotclone.learn.dagger import METHOD_CLASSES

        return tuple(METHOD_CLASSES)

    def __getitem__(self, i):  # type: ignore[override]
        return self._names()[i]

    def __len__(self) -> int:
        return len(self._names())


def option(
    default: Any,
    help: str,
    *,
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
    high_open: bool = False,
    choices: Sequence[str] | None = None,
) -> Any:
    """A configuration field: its default, a one-line description, and optionally its valid
    range ``[low, high]`` (``low_open``/``high_open`` exclude the bound) or valid names."""
    meta = {
        "help": help,
        "low": low,
        "high": high,
        "low_open": low_open,
        "high_open": high_open,
        "choices": choices,
    }
    if isinstance(default, list):
        default = tuple(default)
    return field(default=default, metadata=meta)


@dataclass(frozen=True)
class AircraftSection:
    """The aircraft every stage flies and trains for."""

    name: str = option("f16", "aircraft (pilotclone.aircraft registry; jsbsim:NAME too)")
    xcg: float = option(0.35, "centre of gravity, fraction of the chord", low=0.0, high=1.0,
                        low_open=True, high_open=True)  # fmt: skip


@dataclass(frozen=True)
class DemosSection:
    """``pilotclone demos``: the expert's demonstrations (then ``plot demos``)."""

    grid: str = option("thesis56", "trim points: a grid name or SPEEDS@ALTITUDES")
    mode: str = option("guided", "expert mode", choices=("guided", "replay"))
    expert: str = option(
        "ndi", "the expert: ndi or indi, or NAME:max-g=G (its load-factor limit, g)"
    )
    workers: int = option(1, "worker processes", low=1, high=256)

    def __post_init__(self) -> None:
        from pilotclone.errors import UnknownNameError
        from pilotclone.sim.experts import EXPERT_FORM, check_expert

        try:
            check_expert(self.expert)
        except (UnknownNameError, ValueError) as e:
            raise ConfigError(f"demos.expert: {e} (written {EXPERT_FORM})") from None


@dataclass(frozen=True)
class TrainSection:
    """``pilotclone train``: behaviour cloning (:class:`~pilotclone.policy.PolicyConfig`)."""

    features: str = option("dcm20", "feature set (pilotclone.data.features)")
    window: int = option(50, "window length, samples", low=1, high=705)
    hidden: int = option(64, "encoder LSTM units", low=1, high=4096)
    pred_layers: int = option(2, "prediction-branch LSTM layers", low=1, high=16)
    max_epochs: int = option(40, "epoch limit", low=1, high=100_000)
    patience: int = option(6, "early-stopping patience, epochs", low=1, high=100_000)
    batch_size: int = option(256, "windows per batch", low=1, high=1_000_000)
    lr: float = option(1e-3, "Adam learning rate", low=0.0, high=1.0, low_open=True)
    seed: int = option(0, "seed of the network and the batches", low=0, high=MAX_SEED)
    include_failed: bool = option(False, "train on runs the expert failed too")
    limit_weight: float = option(0.0, "extra elevator loss weight on samples above 8 g",
                                 low=0.0, high=1000.0)  # fmt: skip
    network: str = option("lstm-ae", "network: the thesis' composite LSTM autoencoder or the "
                          "causal temporal convolution", choices=("lstm-ae", "tcn"))  # fmt: skip
    chunk: int = option(64, "tcn: consecutive windows per training chunk", low=1, high=705)
    recon_weight: float = option(0.1, "lstm-ae: reconstruction loss weight (0: no decoder "
                                 "pass)", low=0.0, high=1000.0)  # fmt: skip
    ema: float = option(0.0, "keep the moving average of the weights, this decay per step "
                        "(0: off)", low=0.0, high=0.9999)  # fmt: skip


@dataclass(frozen=True)
class CriticalSection:
    """``pilotclone critical-error``: the critical rate-tracking error for the gate."""

    grid: str = option("600,750,900@10000,15000,20000",
                       "trim points: a grid name or SPEEDS@ALTITUDES")  # fmt: skip
    iterations: int = option(5, "bisection steps", low=1, high=30)
    max_error_dps: float = option(240.0, "largest error tried, deg/s", low=0.0, high=1000.0,
                                  low_open=True)  # fmt: skip
    workers: int = option(1, "worker processes", low=1, high=256)


@dataclass(frozen=True)
class DaggerSection:
    """``pilotclone dagger``: the main DAgger loop
    (:class:`~pilotclone.learn.dagger.DaggerConfig`)."""

    method: str = option("limit", "DAgger method", choices=_RegisteredMethods())
    iterations: int = option(3, "DAgger iterations", low=1, high=100)
    limit_dps: float = option(0.0, "gate limit, deg/s (0: the critical stage's)", low=0.0,
                              high=1000.0)  # fmt: skip
    margin: float = option(1.0, "gate threshold = limit x margin", low=0.0, high=10.0,
                           low_open=True)  # fmt: skip
    hand_back: float = option(0.3, "hand back below this fraction of the threshold (0: never)",
                              low=0.0, high=1.0, high_open=True)  # fmt: skip
    reference: str = option("guided", "gate reference", choices=("guided", "same-time", "nearest"))
    envelope_guard: bool = option(True, "the gate also hands over outside the g / alpha band")
    guard_max_g: float = option(8.7, "envelope guard: the expert takes over above this load "
                                "factor, g", low=1.0, high=12.0, low_open=True)  # fmt: skip
    guard_back_g: float = option(0.5, "envelope guard: hand back only this far inside the "
                                 "band, g", low=0.0, high=5.0)  # fmt: skip
    limit_weight: float = option(0.0, "retraining: extra elevator loss weight on samples "
                                 "above 8 g (0: the trained policy's own)", low=0.0,
                                 high=1000.0)  # fmt: skip
    recovery_limit_dps: float = option(10.0, "threshold from the recovery phase on, deg/s "
                                       "(0: the limit)", low=0.0, high=1000.0)  # fmt: skip
    lead_in_s: float = option(1.0, "seconds before a hand-over kept", low=0.0, high=30.0)
    beta0: float = option(0.5, "classic DAgger: expert share, iteration 1", low=0.0, high=1.0)
    dart_noise: float = option(0.05, "DART: noise, fraction of limits", low=0.0, high=1.0)
    offsets: int = option(0, "extra runs per training point per round, from seeded offset "
                          "starts", low=0, high=16)  # fmt: skip
    turbulence: str = option("none", "turbulence each round is flown in (evaluation stays "
                             "undisturbed)",
                             choices=("none", "turbulence-light", "turbulence-moderate",
                                      "turbulence-severe"))  # fmt: skip
    epochs: int = option(10, "epoch limit of each retraining", low=1, high=100_000)
    window_budget: int = option(0, "windows each retraining epoch draws from the aggregate "
                                "(0: every window)", low=0, high=100_000_000)  # fmt: skip
    newest_weight: float = option(1.0, "draw weight of the newest round's windows", low=1.0,
                                  high=1000.0)  # fmt: skip
    ema: float = option(-1.0, "retraining: moving-average decay of the weights (-1: the "
                        "trained policy's own, 0: off)", low=-1.0, high=0.9999)  # fmt: skip
    select: str = option("closed-loop", "epoch kept from each retraining",
                         choices=("closed-loop", "validation"))  # fmt: skip
    from_scratch: bool = option(False, "retrain from scratch instead of a warm start")
    train_grid: str = option("thesis56", "grid flown each round: a name or SPEEDS@ALTITUDES")
    eval_grids: tuple[str, ...] = option(("thesis56", "heldout72"),
                                         "grids each iteration is evaluated on")  # fmt: skip
    seed: int = option(0, "seed of the rounds' random draws", low=0, high=MAX_SEED)


@dataclass(frozen=True)
class EnsembleSection:
    """``pilotclone ensemble``: behaviour cloning and the ``[dagger]`` loop repeated with
    seeds +1, +2, ..., and the final policies flown as one (the mean of their commands)."""

    members: int = option(1, "independent loops averaged (1: no ensemble)", low=1, high=8)


@dataclass(frozen=True)
class BaselinesSection:
    """The comparison loops: the ``[dagger]`` settings with another method each."""

    methods: tuple[str, ...] = option((), "methods flown as baselines (dagger, dart)",
                                      choices=("dagger", "dart"))  # fmt: skip


@dataclass(frozen=True)
class EvaluateSection:
    """``pilotclone evaluate --policy``: the final policy against the expert."""

    grids: tuple[str, ...] = option(
        ("thesis56", "heldout72"), "grids: names or SPEEDS@ALTITUDES (one custom at most)"
    )


@dataclass(frozen=True)
class RobustnessSection:
    """``pilotclone evaluate --disturbance NAME --seed N``: each pilot in each disturbance."""

    grid: str = option("heldout72", "trim points: a grid name or SPEEDS@ALTITUDES")
    disturbances: tuple[str, ...] = option(
        ("offsets", "turbulence-light"), "presets (docs/robustness.md); NAME,NAME composes"
    )
    seeds: tuple[int, ...] = option((0,), "seeds of the disturbances", low=0, high=MAX_SEED)
    pilots: tuple[str, ...] = option(("dagger",), "policies flown: dagger (final), train (BC), "
                                     "ensemble (the [ensemble] stage's, members >= 2)",
                                     choices=("dagger", "train", "ensemble"))  # fmt: skip


@dataclass(frozen=True)
class TransferSection:
    """``pilotclone transfer``: the final policy moved to each target aircraft
    (:class:`~pilotclone.learn.transfer.TransferConfig`)."""

    targets: tuple[str, ...] = option(("jsbsim:f16:surface",),
                                      "target aircraft (none: no transfer)")  # fmt: skip
    demos: int = option(4, "target demonstrations, spread over the envelope", low=1, high=147)
    variants: tuple[str, ...] = option(("a", "c"), "a transfer, b from scratch, c unchanged, "
                                       "d full fine-tuning, e a + one Limit-DAgger round, "
                                       "f a + one iteration of the Limit-DAgger loop",
                                       choices=("a", "b", "c", "d", "e", "f"))  # fmt: skip
    grids: tuple[str, ...] = option(("heldout72",), "the target's evaluation grids")
    every: int = option(1, "evaluate every k-th point of each grid", low=1, high=1000)
    epochs: int = option(200, "transfer fine-tuning epochs (lr 1e-5)", low=1, high=100_000)
    scaling: str = option("keep", "input/output scaling", choices=("keep", "refit"))
    seed: int = option(0, "seed of the fine-tuning", low=0, high=MAX_SEED)


@dataclass(frozen=True)
class ReportSection:
    """``pilotclone report``."""

    strict: bool = option(False, "a damaged file is an error instead of a warning")


@dataclass(frozen=True)
class PipelineConfig:
    """The whole configuration: one section per TOML table.

    Extension point: a new stage's settings are a new section here (a frozen dataclass of
    :func:`option` fields) and its table name in :data:`SECTIONS`; the stage names the
    section in its ``sections`` (``pipeline.stages``)."""

    aircraft: AircraftSection = field(default_factory=AircraftSection)
    demos: DemosSection = field(default_factory=DemosSection)
    train: TrainSection = field(default_factory=TrainSection)
    critical: CriticalSection = field(default_factory=CriticalSection)
    dagger: DaggerSection = field(default_factory=DaggerSection)
    ensemble: EnsembleSection = field(default_factory=EnsembleSection)
    baselines: BaselinesSection = field(default_factory=BaselinesSection)
    evaluate: EvaluateSection = field(default_factory=EvaluateSection)
    robustness: RobustnessSection = field(default_factory=RobustnessSection)
    transfer: TransferSection = field(default_factory=TransferSection)
    report: ReportSection = field(default_factory=ReportSection)

    def section(self, name: str) -> Any:
        return getattr(self, name)

    def slice_hash(self, names: tuple[str, ...]) -> str:
        """The sha256 of the sections ``names`` (what a stage reads): equal exactly when
        every value in them is equal."""
        d = {n: asdict(getattr(self, n)) for n in names}
        return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()

    def to_dict(self) -> dict[str, dict[str, Any]]:
        return {n: {k: _plain(v) for k, v in asdict(getattr(self, n)).items()} for n in SECTIONS}


#: TOML table name -> section class, in the order the stages use them.
SECTIONS: dict[str, type] = {
    f.name: typing.get_type_hints(PipelineConfig)[f.name] for f in fields(PipelineConfig)
}


def _plain(v: Any) -> Any:
    return list(v) if isinstance(v, tuple) else v


# --- types ------------------------------------------------------------------------------


def _kind(tp: Any) -> tuple[type, type | None]:
    """A field's TOML type: (scalar type, None) or (tuple, element type)."""
    origin = typing.get_origin(tp)
    if origin is tuple:
        return tuple, typing.get_args(tp)[0]
    if origin in (typing.Union, types.UnionType):  # pragma: no cover - no optional fields
        raise TypeError(f"optional fields are not TOML: {tp}")
    return tp, None


_TYPE_NAMES = {str: "a string", int: "an integer", float: "a number", bool: "true or false"}


def _type_name(tp: type, elem: type | None) -> str:
    if tp is tuple:
        return f"an array of {_TYPE_NAMES[elem].split(' ', 1)[1]}s"  # type: ignore[index]
    return _TYPE_NAMES[tp]


def _toml_type(v: Any) -> str:
    if isinstance(v, bool):
        return "a boolean"
    if isinstance(v, int):
        return "an integer"
    if isinstance(v, float):
        return "a float"
    if isinstance(v, str):
        return "a string"
    if isinstance(v, list):
        return "an array"
    if isinstance(v, dict):
        return "a table"
    return type(v).__name__


def _scalar(key: str, v: Any, tp: type, what: str) -> Any:
    """``v`` as ``tp`` (an integer is a number too), or a ConfigError naming ``key``."""
    ok = (
        isinstance(v, bool)
        if tp is bool
        else isinstance(v, tp) and not isinstance(v, bool)
        if tp in (int, str)
        else isinstance(v, int | float) and not isinstance(v, bool)
    )
    if not ok:
        raise ConfigError(f"{key}: expected {what}, got {_toml_type(v)} ({v!r})")
    return float(v) if tp is float else v


def _range_text(m: dict[str, Any]) -> str:
    lo = "(" if m["low_open"] else "["
    hi = ")" if m["high_open"] else "]"
    return f"{lo}{_num(m['low'])}, {_num(m['high'])}{hi}"


def _num(x: float | None) -> str:
    if x is None:
        return "inf"
    return f"{x:,}" if isinstance(x, int) or float(x).is_integer() else f"{x:g}"


def _check_value(key: str, v: Any, m: dict[str, Any]) -> None:
    if isinstance(v, int | float) and not isinstance(v, bool):
        if not math.isfinite(v):
            raise ConfigError(f"{key}: must be finite, got {v!r}; valid range {_range_text(m)}")
        lo, hi = m["low"], m["high"]
        bad = (lo is not None and (v < lo or (m["low_open"] and v == lo))) or (
            hi is not None and (v > hi or (m["high_open"] and v == hi))
        )
        if bad:
            raise ConfigError(f"{key}: {v!r} is out of range; valid range {_range_text(m)}")
    if m["choices"] is not None and isinstance(v, str) and v not in m["choices"]:
        raise ConfigError(f"{key}: unknown value {v!r}; valid: {', '.join(m['choices'])}")


def _section(name: str, cls: type, table: Any, base: Any) -> Any:
    if not isinstance(table, dict):
        raise ConfigError(f"[{name}]: expected a table, got {_toml_type(table)}")
    hints = typing.get_type_hints(cls)
    valid = [f.name for f in fields(cls)]
    values: dict[str, Any] = {}
    for key, v in table.items():
        full = f"{name}.{key}"
        if key not in valid:
            raise ConfigError(f"unknown key {full!r}; valid keys of [{name}]: {', '.join(valid)}")
        f = next(f for f in fields(cls) if f.name == key)
        tp, elem = _kind(hints[key])
        what = _type_name(tp, elem)
        if tp is tuple:
            if not isinstance(v, list):
                raise ConfigError(f"{full}: expected {what}, got {_toml_type(v)} ({v!r})")
            items = tuple(_scalar(f"{full}[{i}]", x, elem, what) for i, x in enumerate(v))  # type: ignore[arg-type]
            for i, x in enumerate(items):
                _check_value(f"{full}[{i}]", x, f.metadata)
            values[key] = items
        else:
            values[key] = _scalar(full, v, tp, what)
            _check_value(full, values[key], f.metadata)
    return replace(base, **values)


def from_dict(doc: dict[str, Any], base: PipelineConfig | None = None) -> PipelineConfig:
    """``doc`` (a parsed TOML document) over ``base`` (default: the defaults), checked key by
    key, then as a whole (:func:`check`)."""
    cfg = base or PipelineConfig()
    parts: dict[str, Any] = {}
    for name, table in doc.items():
        if name not in SECTIONS:
            if not isinstance(table, dict):
                raise ConfigError(
                    f"unknown key {name!r} at the top level; the configuration holds only "
                    f"tables: {', '.join(f'[{s}]' for s in SECTIONS)}"
                )
            raise ConfigError(f"unknown table [{name}]; valid tables: {', '.join(SECTIONS)}")
        parts[name] = _section(name, SECTIONS[name], table, getattr(cfg, name))
    return replace(cfg, **parts)


def check(cfg: PipelineConfig) -> PipelineConfig:
    """Check the names other modules register (aircraft, grids, feature sets, disturbances)
    and what only the whole configuration shows; returns ``cfg``. Cheap: nothing is flown."""
    from pilotclone.aircraft import get_aircraft
    from pilotclone.data.features import FEATURE_SETS

    try:
        get_aircraft(cfg.aircraft.name, xcg=cfg.aircraft.xcg)
    except (PilotcloneError, ValueError) as e:
        raise ConfigError(f"aircraft.name / aircraft.xcg: {e}") from None
    if cfg.train.features not in FEATURE_SETS:
        raise ConfigError(
            f"train.features: unknown feature set {cfg.train.features!r}; valid: "
            f"{', '.join(FEATURE_SETS)}"
        )
    for key, grid in (
        ("demos.grid", cfg.demos.grid),
        ("critical.grid", cfg.critical.grid),
        ("dagger.train_grid", cfg.dagger.train_grid),
        ("robustness.grid", cfg.robustness.grid),
        *((f"dagger.eval_grids[{i}]", g) for i, g in enumerate(cfg.dagger.eval_grids)),
        *((f"evaluate.grids[{i}]", g) for i, g in enumerate(cfg.evaluate.grids)),
        *((f"transfer.grids[{i}]", g) for i, g in enumerate(cfg.transfer.grids)),
    ):
        grid_points_of(grid, key)
    for key, values in (
        ("dagger.eval_grids", cfg.dagger.eval_grids),
        ("evaluate.grids", cfg.evaluate.grids),
        ("robustness.disturbances", cfg.robustness.disturbances),
        ("robustness.seeds", cfg.robustness.seeds),
        ("robustness.pilots", cfg.robustness.pilots),
        ("baselines.methods", cfg.baselines.methods),
        ("transfer.targets", cfg.transfer.targets),
        ("transfer.variants", cfg.transfer.variants),
        ("transfer.grids", cfg.transfer.grids),
    ):
        dup = sorted({str(v) for v in values if values.count(v) > 1})
        if dup:
            raise ConfigError(f"{key}: {', '.join(dup)} given twice")
    for key, values in (("dagger.eval_grids", cfg.dagger.eval_grids),
                        ("evaluate.grids", cfg.evaluate.grids)):  # fmt: skip
        if not values:
            raise ConfigError(f"{key}: give at least one grid")
    if sum("@" in g for g in cfg.evaluate.grids) > 1:
        raise ConfigError(
            "evaluate.grids: at most one SPEEDS@ALTITUDES grid (each is reported as 'custom')"
        )
    if cfg.transfer.targets and not (cfg.transfer.variants and cfg.transfer.grids):
        raise ConfigError("transfer: targets need at least one variant and one grid")
    for i, t in enumerate(cfg.transfer.targets):
        try:  # the name only: a JSBSim aircraft is loaded when the stage runs
            _check_aircraft_name(t)
        except (PilotcloneError, ValueError) as e:
            raise ConfigError(f"transfer.targets[{i}]: {e}") from None
    if cfg.robustness.disturbances and not (cfg.robustness.seeds and cfg.robustness.pilots):
        raise ConfigError("robustness: disturbances need at least one seed and one pilot")
    if "ensemble" in cfg.robustness.pilots and cfg.ensemble.members < 2:
        raise ConfigError(
            "robustness.pilots: 'ensemble' flies the [ensemble] stage's pilot, which needs "
            f"ensemble.members >= 2 (got {cfg.ensemble.members}); valid pilots then: dagger, train"
        )
    from pilotclone.sim.disturbances import parse_disturbances

    for i, d in enumerate(cfg.robustness.disturbances):
        try:
            parse_disturbances(d)
        except (PilotcloneError, ValueError) as e:
            raise ConfigError(f"robustness.disturbances[{i}]: {e}") from None
    return cfg


def _check_aircraft_name(name: str) -> None:
    """An aircraft name :func:`~pilotclone.aircraft.get_aircraft` knows (a JSBSim name is
    resolved against the package's aircraft without loading it)."""
    from pilotclone.aircraft.registry import JSBSIM_PATTERN, aircraft_names
    from pilotclone.errors import UnknownNameError

    if name.strip().lower().startswith("jsbsim:"):
        from pilotclone.aircraft.jsbsim import parse_jsbsim_name

        parse_jsbsim_name(name)
    elif name.strip().lower() not in aircraft_names():
        raise UnknownNameError("aircraft", name, [*aircraft_names(), JSBSIM_PATTERN])


def grid_points_of(grid: str, key: str = "grid") -> Any:
    """The trim points of a grid name, ``random:N[:SEED]`` or ``SPEEDS@ALTITUDES`` (each a
    list ``600,700`` or a range ``600:900:50``) as :class:`~pilotclone.sim.grids.TrimPoints`;
    a ConfigError naming ``key`` otherwise."""
    from pilotclone.sim.grids import spec_points

    try:
        return spec_points(grid)
    except (PilotcloneError, ValueError) as e:
        raise ConfigError(
            f"{key}: {grid!r} is not a grid: {e} (a grid name, random:N[:SEED], or "
            "SPEEDS@ALTITUDES such as 600,750,900@10000,15000)"
        ) from None


# --- reading ----------------------------------------------------------------------------


def profile_text(name: str) -> str:
    """The TOML text of the built-in profile ``name``."""
    if name not in PROFILES:
        raise ConfigError(f"unknown profile {name!r}; valid: {', '.join(PROFILES)}")
    return (resources.files("pilotclone.pipeline") / "profiles" / PROFILES[name]).read_text(
        encoding="utf-8"
    )


def _parse(text: str, where: str) -> dict[str, Any]:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{where}: not valid TOML ({e})") from None


def parse_override(item: str) -> dict[str, Any]:
    """``SECTION.KEY=VALUE`` as a one-key document; VALUE is read as a TOML value, and as a
    string when it is not one (``train.features=dcm20`` needs no quotes)."""
    key, sep, raw = item.partition("=")
    parts = key.strip().split(".")
    if not sep or len(parts) != 2 or not all(parts):
        raise ConfigError(
            f"--set {item!r}: expected SECTION.KEY=VALUE (e.g. train.features=thesis18, "
            'dagger.iterations=5, evaluate.grids=["heldout72"])'
        )
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    return {parts[0]: {parts[1]: value}}


def load_config(
    profile: str = "quick",
    config_file: str | Path | None = None,
    overrides: list[str] | tuple[str, ...] = (),
) -> PipelineConfig:
    """The profile, then ``config_file`` over it, then each ``SECTION.KEY=VALUE`` of
    ``overrides``; validated (:class:`ConfigError` names what is wrong). Reads files only."""
    cfg = from_dict(_parse(profile_text(profile), f"profile {profile!r}"))
    if config_file is not None:
        p = Path(config_file)
        if not p.is_file():
            raise ConfigError(f"--config {p}: no such file")
        try:
            text = p.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as e:
            raise ConfigError(f"--config {p}: cannot be read ({e})") from None
        cfg = from_dict(_parse(text, str(p)), cfg)
    for item in overrides:
        cfg = from_dict(parse_override(item), cfg)
    return check(cfg)


# --- writing ----------------------------------------------------------------------------


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v)  # shortest text that reads back to the same float
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)  # a JSON string is a TOML basic string
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"not a TOML value: {v!r}")  # pragma: no cover - the schema has no other


def to_toml(cfg: PipelineConfig, header: str = "") -> str:
    """Every key of ``cfg`` as TOML, each with its description as a comment; reads back
    (:func:`from_dict` of :func:`tomllib.loads`) to ``cfg``."""
    lines = [f"# {line}" if line else "#" for line in header.splitlines()]
    for name, cls in SECTIONS.items():
        sec = getattr(cfg, name)
        lines += ["", f"[{name}]"]
        for f in fields(cls):
            m = f.metadata
            note = m["help"]
            if m["choices"]:
                note += f"; one of {', '.join(m['choices'])}"
            elif m["low"] is not None or m["high"] is not None:
                note += f"; {_range_text(m)}"
            lines.append(f"{f.name} = {_toml_value(getattr(sec, f.name))}  # {note}")
    return "\n".join(lines).lstrip("\n") + "\n"


def key_table() -> list[tuple[str, str, str, str]]:
    """(key, default, valid, description) of every key, for the documentation."""
    rows = []
    for name, cls in SECTIONS.items():
        for f in fields(cls):
            m = f.metadata
            default = f.default
            valid = (
                ", ".join(m["choices"])
                if m["choices"]
                else _range_text(m)
                if m["low"] is not None or m["high"] is not None
                else ""
            )
            rows.append((f"{name}.{f.name}", _toml_value(default), valid, m["help"]))
    return rows
