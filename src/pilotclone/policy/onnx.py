"""The learned pilot as an ONNX model, and a pilot that flies it on onnxruntime.

**What is exported.** Only the path that flies: the encoder LSTM over the window and the
one-step prediction branch with its head (``CompositeLSTMAutoencoder.act``); the decoder and
the reconstruction head, used only in training, are left out. One input, one output, the
batch axis dynamic (any batch from 1):

* ``windows`` float32 (batch, W, F): each aircraft's last W feature vectors, oldest first,
  each feature min-max scaled to [0, 1] with the policy's scaler, ``(f - low) / (high - low)``
  (a constant feature, ``high == low``, divides by 1);
* ``commands`` float32 (batch, 4): normalised commands, throttle 0..1 (sigmoid), elevator,
  aileron and rudder -1..1 of their position limits (tanh), as
  :meth:`~pilotclone.aircraft.base.ControlLimits.normalise` defines them.

**The scaling is recorded, not folded in.** The model's metadata (``metadata_props``, key
``"pilotclone"``, a JSON object) carries the scaler's ``low``/``high``, the feature names and
set, the window length, the config, the aircraft the policy was trained for and its control
limits, and the flight context. The scaling stays outside the graph because the features
themselves (Euler angles made continuous, position relative to the start, ...) are computed
outside it anyway, from state the pilot keeps between steps (see
:mod:`pilotclone.data.features`); because scaling in float64 before the float32 window keeps
the window identical to the torch pilot's, bit for bit, so both backends share one window
implementation (:class:`~pilotclone.policy.runtime.WindowedPilot`) and agree to the network's
rounding alone; and because the output mapping belongs to the aircraft flown (the pilot is
given its ``ControlLimits``: ``limits.denormalise`` then ``limits.clip``), not to the policy.

Metadata JSON::

    {"kind": "pilotclone-onnx-policy", "format_version": 1, "data_schema_version": ...,
     "config": {PolicyConfig}, "feature_set": ..., "features": [...],
     "scaler": {"low": [...], "high": [...]}, "window": W,
     "aircraft": "f16", "control_limits": {"low": [...], "high": [...]} | null,
     "context": {...}, "training": {...},
     "input": {"name": "windows", ...}, "output": {"name": "commands", ...}}

:func:`export_onnx` writes the file atomically after checking that onnxruntime's commands
match torch's within :data:`PARITY_ATOL` on random windows at batch 1 and a larger batch.
:func:`load_onnx_policy` checks the file (an ONNX model, with our metadata, of this format
and data schema, for the features this version computes, with the expected input and output)
and names what is wrong otherwise.

**Content hash.** The metadata also records ``"content_sha256"``: the sha256 of the metadata
JSON without that key (keys sorted) and of the graph (nodes and weights, protobuf's
deterministic serialisation). :func:`load_onnx_policy` recomputes it after the checks above
and refuses a model whose hash does not match (a flipped bit in its weights); a model
exported before pilotclone recorded the hash loads with an
:class:`~pilotclone.policy.checkpoint.UnsealedCheckpointWarning` (export it again to seal it).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import warnings
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pilotclone.aircraft.base import Array, ControlLimits
from pilotclone.atomic import atomic_path
from pilotclone.data.features import FEATURE_SETS
from pilotclone.data.files import SCHEMA_VERSION as DATA_SCHEMA_VERSION
from pilotclone.data.windows import MinMaxScaler
from pilotclone.errors import PilotcloneError
from pilotclone.policy.checkpoint import (
    CONTENT_HASH_KEY,
    PolicyCheckpoint,
    UnsealedCheckpointWarning,
    _canonical,
    _decode,
    _encode,
)
from pilotclone.policy.model import PolicyConfig
from pilotclone.policy.runtime import WindowedPilot

#: The oldest ONNX opset the torch exporter writes (its dynamo path starts at 18).
MIN_OPSET = 18
KIND = "pilotclone-onnx-policy"
FORMAT_VERSION = 1
"""Version of the exported model's metadata and signature."""
METADATA_KEY = "pilotclone"
INPUT_NAME = "windows"
OUTPUT_NAME = "commands"
BATCH_AXIS = "batch"
PARITY_ATOL = 1e-5
"""Largest difference between onnxruntime's and torch's normalised commands export accepts."""
PRODUCER = "pilotclone"

_IO_DOC = {
    "input": {
        "name": INPUT_NAME,
        "dtype": "float32",
        "shape": [BATCH_AXIS, "window", "n_features"],
        "meaning": "last `window` feature vectors per aircraft, oldest first, each feature "
        "min-max scaled: (f - scaler.low) / (scaler.high - scaler.low), 1 where high == low",
    },
    "output": {
        "name": OUTPUT_NAME,
        "dtype": "float32",
        "shape": [BATCH_AXIS, 4],
        "meaning": "normalised commands: throttle 0..1 of control_limits low..high "
        "(low + n (high - low)); elevator, aileron, rudder -1..1 of the position limit on "
        "their own side (n high for n >= 0, n (-low) below); then clipped to low..high",
    },
}


class OnnxPolicyError(PilotcloneError, ValueError):
    """An ONNX file that is missing, damaged, not exported by pilotclone, of another format
    or data schema, or whose export does not match the torch network."""


@dataclass
class OnnxPolicy:
    """An exported policy: the ONNX model (serialised) and what the pilot needs around it."""

    path: Path
    config: PolicyConfig
    features: tuple[str, ...]
    scaler: MinMaxScaler
    model_bytes: bytes = field(repr=False)
    aircraft: str = "f16"
    context: dict[str, Any] = field(default_factory=dict)
    training: dict[str, Any] = field(default_factory=dict)
    opset: int = 0

    def session(self, threads: int | None = 1):
        """An onnxruntime session on the CPU; ``threads`` intra-op threads (onnxruntime's
        default, one per physical core, when None)."""
        import onnxruntime as ort

        so = ort.SessionOptions()
        so.intra_op_num_threads = 0 if threads is None else int(threads)
        so.inter_op_num_threads = 1
        so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        so.log_severity_level = 3  # errors only
        try:
            return ort.InferenceSession(self.model_bytes, so, providers=["CPUExecutionProvider"])
        except Exception as e:  # onnxruntime raises its own pybind classes, no common base
            raise OnnxPolicyError(
                f"{self.path}: onnxruntime cannot load the model ({type(e).__name__}: {e})"
            ) from None


class OnnxPilot(WindowedPilot):
    """Pilot protocol over an exported policy, run by onnxruntime: the same windows and
    command mapping as :class:`~pilotclone.policy.runtime.PolicyPilot` (both are
    :class:`~pilotclone.policy.runtime.WindowedPilot`), the forward pass on onnxruntime.

    ``threads``: onnxruntime's intra-op threads (its default, one per physical core, when
    None).
    """

    backend = "onnxruntime"

    def __init__(
        self,
        policy: OnnxPolicy,
        limits: ControlLimits,
        *,
        threads: int | None = None,
        load_factor_fn: Callable[[], Array] | None = None,
    ) -> None:
        super().__init__(
            policy.config.feature_set,
            policy.features,
            policy.config.window,
            policy.scaler,
            limits,
            load_factor_fn=load_factor_fn,
        )
        self.policy = policy
        self.threads = threads
        self._session = policy.session(threads)

    @classmethod
    def for_aircraft(cls, policy: OnnxPolicy, aircraft, **kwargs) -> OnnxPilot:
        """The pilot for an aircraft object: its limits, and its load factor as the ``an``
        feature (an external simulator passes ``limits`` and ``load_factor_fn`` instead)."""
        return cls(
            policy, aircraft.control_limits, load_factor_fn=lambda: aircraft.load_factor, **kwargs
        )

    def _infer(self, windows: np.ndarray) -> Array:
        return self._session.run([OUTPUT_NAME], {INPUT_NAME: windows})[0]


# --- export ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class ExportResult:
    """What :func:`export_onnx` wrote and how closely onnxruntime matched torch."""

    path: str
    bytes: int
    opset: int
    window: int
    n_features: int
    n_parameters: int
    parity_batches: tuple[int, ...]
    parity_max_abs_diff: float

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def _act_module(ckpt: PolicyCheckpoint):
    """The torch module whose ``forward`` is what flies (``model.act``), in eval mode."""
    from torch import nn

    class PolicyAct(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.model = ckpt.build()

        def forward(self, windows):
            return self.model.act(windows)

    return PolicyAct().eval()


@contextlib.contextmanager
def _quiet_exporter() -> Iterator[None]:
    """Silence the exporter's warnings and log lines (missing torchvision ops, deprecations)."""
    log = logging.getLogger("torch.onnx")
    level = log.level
    log.setLevel(logging.ERROR)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            yield
    finally:
        log.setLevel(level)


def _limits_meta(aircraft: str) -> dict[str, list[float]] | None:
    """The trained-for aircraft's position limits (None if this pilotclone has no such
    aircraft)."""
    from pilotclone.aircraft import get_aircraft
    from pilotclone.errors import UnknownNameError

    try:
        lim = get_aircraft(aircraft).control_limits
    except UnknownNameError:
        return None
    return {"low": lim.low.tolist(), "high": lim.high.tolist()}


def _json_part(obj: dict[str, Any], where: str) -> Any:
    tensors: dict[str, Any] = {}
    enc = _encode(dict(obj), tensors, where)
    if tensors:
        raise OnnxPolicyError(f"cannot export the checkpoint's {where}: it holds tensors")
    return enc


def export_metadata(ckpt: PolicyCheckpoint) -> dict[str, Any]:
    """The metadata JSON object stored in the exported model (see the module's doc)."""
    return {
        "kind": KIND,
        "format_version": FORMAT_VERSION,
        "data_schema_version": DATA_SCHEMA_VERSION,
        "config": ckpt.config.to_dict(),
        "feature_set": ckpt.config.feature_set,
        "features": list(ckpt.features),
        "scaler": ckpt.scaler.to_dict(),
        "window": ckpt.config.window,
        "aircraft": ckpt.aircraft,
        "control_limits": _limits_meta(ckpt.aircraft),
        "context": _json_part(ckpt.context, "context"),
        "training": _json_part(ckpt.training, "training"),
        **_IO_DOC,
    }


def parity_windows(batch: int, window: int, n_features: int, seed: int = 0) -> np.ndarray:
    """Random windows (batch, W, F) float32 of scaled features, seeded: uniform in
    -0.25..1.25 (the scaled range and a little outside it, where a flown pilot's features
    go)."""
    rng = np.random.default_rng(seed)
    return rng.uniform(-0.25, 1.25, size=(batch, window, n_features)).astype(np.float32)


def torch_commands(ckpt_or_module, windows: np.ndarray) -> np.ndarray:
    """The torch network's normalised commands (B, 4) for ``windows`` (float32)."""
    import torch

    module = (
        _act_module(ckpt_or_module)
        if isinstance(ckpt_or_module, PolicyCheckpoint)
        else ckpt_or_module
    )
    with torch.inference_mode():
        return module(torch.from_numpy(np.ascontiguousarray(windows))).numpy()


def export_onnx(
    ckpt: PolicyCheckpoint,
    path: str | Path,
    *,
    opset: int | None = None,
    parity_batches: tuple[int, ...] = (1, 7),
    seed: int = 0,
) -> ExportResult:
    """Export the flying path of ``ckpt``'s network to ONNX at ``path`` (atomically).

    The batch axis is dynamic. Before writing, onnxruntime runs the exported model on seeded
    random windows at each batch size of ``parity_batches``; if its commands differ from
    torch's by more than :data:`PARITY_ATOL`, nothing is written and
    :class:`OnnxPolicyError` says by how much. ``opset``: the ONNX opset, from
    :data:`MIN_OPSET` to the installed onnx's newest (the exporter's default when None); a
    model the exporter wrote at another opset than asked is refused, not written.
    """
    import onnx
    import torch

    path = Path(path)
    if path.suffix.lower() != ".onnx":
        raise OnnxPolicyError(f"{path}: an exported policy's file name ends in .onnx")
    newest = onnx.defs.onnx_opset_version()
    if opset is not None and not (
        isinstance(opset, int) and not isinstance(opset, bool) and MIN_OPSET <= opset <= newest
    ):
        raise OnnxPolicyError(
            f"opset {opset!r} cannot be exported; valid: {MIN_OPSET}..{newest} (the torch "
            "exporter's oldest to the installed onnx's newest)"
        )
    meta = export_metadata(ckpt)
    module = _act_module(ckpt)
    w, f = ckpt.config.window, len(ckpt.features)
    example = torch.from_numpy(parity_windows(2, w, f, seed))
    kwargs: dict[str, Any] = {} if opset is None else {"opset_version": int(opset)}
    with _quiet_exporter():
        program = torch.onnx.export(
            module,
            (example,),
            dynamo=True,
            input_names=[INPUT_NAME],
            output_names=[OUTPUT_NAME],
            dynamic_shapes={INPUT_NAME: {0: torch.export.Dim(BATCH_AXIS)}},
            optimize=True,
            verbose=False,
            **kwargs,
        )
    proto = program.model_proto
    got = [o.version for o in proto.opset_import if o.domain in ("", "ai.onnx")]
    if opset is not None and got != [opset]:
        raise OnnxPolicyError(
            f"the exporter wrote opset {got[0] if got else 'none'}, not the {opset} asked for; "
            f"nothing written (valid: {MIN_OPSET}..{newest})"
        )
    proto.producer_name = PRODUCER
    proto.doc_string = (
        "pilotclone learned pilot (composite LSTM autoencoder, flying path): "
        f"{INPUT_NAME} float32 (batch, {w}, {f}) scaled features -> "
        f"{OUTPUT_NAME} float32 (batch, 4) normalised commands; see metadata 'pilotclone'"
    )
    del proto.metadata_props[:]
    # the graph as a reader parses it back, hashed with the metadata
    meta[CONTENT_HASH_KEY] = content_sha256(
        meta, onnx.load_model_from_string(proto.SerializeToString()).graph
    )
    entry = proto.metadata_props.add()
    entry.key, entry.value = METADATA_KEY, json.dumps(meta, separators=(",", ":"))
    onnx.checker.check_model(proto)
    data = proto.SerializeToString()
    policy = _policy_from_proto(path, proto, data)
    session = policy.session(threads=1)
    worst = 0.0
    for i, b in enumerate(parity_batches):
        win = parity_windows(b, w, f, seed + 1 + i)
        got = session.run([OUTPUT_NAME], {INPUT_NAME: win})[0]
        diff = float(np.max(np.abs(got - torch_commands(module, win))))
        worst = max(worst, diff)
    if not worst <= PARITY_ATOL:
        raise OnnxPolicyError(
            f"{path}: not written: onnxruntime's commands differ from torch's by {worst:.3g} "
            f"(more than {PARITY_ATOL:g}) on random windows"
        )
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    net = module.model  # the flying path's parameters (no decoder, no reconstruction head)
    n_par = sum(int(p.numel()) for p in net.flying_parameters())
    return ExportResult(
        str(path), len(data), policy.opset, w, f, n_par, tuple(parity_batches), worst
    )


# --- reading ---------------------------------------------------------------------------------


def content_sha256(meta: dict[str, Any], graph) -> str:
    """The exported model's content hash: sha256 of its metadata JSON without
    ``content_sha256`` (keys sorted, no spaces), a NUL, and its graph (protobuf's
    deterministic serialisation)."""
    h = hashlib.sha256(_canonical({k: v for k, v in meta.items() if k != CONTENT_HASH_KEY}))
    h.update(b"\0")
    h.update(graph.SerializeToString(deterministic=True))
    return h.hexdigest()


def _check_content(path: Path, meta: dict[str, Any], proto) -> None:
    """Refuse a model whose content hash does not match; warn about one without a hash."""
    recorded = meta.get(CONTENT_HASH_KEY)
    if recorded is None:
        warnings.warn(
            f"{path}: an ONNX policy without a content hash (exported before pilotclone "
            "recorded one): a change to its weights cannot be detected; export it again to "
            "seal it",
            UnsealedCheckpointWarning,
            stacklevel=4,
        )
        return
    actual = content_sha256(meta, proto.graph)
    if recorded != actual:
        raise _fail(
            path,
            f"its content hash does not match: the file records {CONTENT_HASH_KEY} "
            f"{str(recorded)[:16]}..., its metadata and graph hash to {actual[:16]}...; the "
            "file was changed or damaged after it was exported (a flipped bit in its "
            "weights?): do not fly it; copy it again or export it again",
        )


def _fail(path: Path, msg: str) -> OnnxPolicyError:
    return OnnxPolicyError(f"{path}: {msg}")


def _check_meta(path: Path, meta: Any) -> None:
    if not isinstance(meta, dict):
        raise _fail(path, "pilotclone metadata is not a JSON object")
    if meta.get("kind") != KIND:
        raise _fail(path, f"not a pilotclone ONNX policy (metadata kind {meta.get('kind')!r})")
    if meta.get("format_version") != FORMAT_VERSION:
        raise _fail(
            path,
            f"ONNX policy format version {meta.get('format_version')!r}, this pilotclone "
            f"reads version {FORMAT_VERSION}; export it again with `pilotclone export`",
        )
    if meta.get("data_schema_version") != DATA_SCHEMA_VERSION:
        raise _fail(
            path,
            f"trained on data schema version {meta.get('data_schema_version')!r}, this "
            f"pilotclone writes version {DATA_SCHEMA_VERSION}",
        )
    types = {
        "config": dict,
        "features": list,
        "scaler": dict,
        "aircraft": str,
        "context": dict,
        "training": dict,
    }
    missing = [k for k in types if k not in meta]
    if missing:
        raise _fail(path, f"ONNX policy metadata lacks {missing}")
    for k, t in types.items():
        if not isinstance(meta[k], t):
            raise _fail(
                path,
                f"ONNX policy metadata {k!r} is a {type(meta[k]).__name__}, expected a "
                f"{t.__name__}",
            )
    if not all(isinstance(x, str) for x in meta["features"]):
        raise _fail(path, "ONNX policy metadata 'features' is not a list of names")
    n = len(meta["features"])
    for k in ("low", "high"):
        v = meta["scaler"].get(k)
        ok = isinstance(v, list) and all(
            isinstance(x, int | float) and not isinstance(x, bool) for x in v
        )
        if not ok or len(v) != n:
            raise _fail(
                path, f"ONNX policy scaler {k!r} is not a list of {n} numbers (one per feature)"
            )


def _dims(value_info) -> list[int | str | None]:
    """A graph input's or output's dimensions: sizes, symbolic names, or None."""
    t = value_info.type.tensor_type
    out: list[int | str | None] = []
    for d in t.shape.dim:
        if d.HasField("dim_value"):
            out.append(int(d.dim_value))
        elif d.HasField("dim_param"):
            out.append(d.dim_param)
        else:
            out.append(None)
    return out


def _check_signature(path: Path, proto, window: int, n_features: int) -> None:
    """One float32 input (batch, W, F), one float32 output (batch, 4), batch not fixed."""
    import onnx

    graph = proto.graph
    init = {t.name for t in graph.initializer}
    inputs = [i for i in graph.input if i.name not in init]
    want_in = f"{INPUT_NAME!r} float32 (batch, {window}, {n_features})"
    want_out = f"{OUTPUT_NAME!r} float32 (batch, 4)"
    if len(inputs) != 1 or inputs[0].name != INPUT_NAME:
        raise _fail(path, f"model inputs {[i.name for i in inputs]}, expected one input {want_in}")
    if len(graph.output) != 1 or graph.output[0].name != OUTPUT_NAME:
        raise _fail(
            path,
            f"model outputs {[o.name for o in graph.output]}, expected one output {want_out}",
        )
    for vi, rank, fixed, want in (
        (inputs[0], 3, {1: window, 2: n_features}, want_in),
        (graph.output[0], 2, {1: 4}, want_out),
    ):
        dims = _dims(vi)
        dtype = vi.type.tensor_type.elem_type
        ok = (
            dtype == onnx.TensorProto.FLOAT
            and len(dims) == rank
            and all(dims[i] == v for i, v in fixed.items())
            and not isinstance(dims[0], int)
        )
        if not ok:
            shown = ["?" if d is None else d for d in dims]
            raise _fail(
                path,
                f"{vi.name!r} is {onnx.TensorProto.DataType.Name(dtype).lower()} {shown}, "
                f"the metadata says {want} with a dynamic batch axis",
            )


def _policy_from_proto(path: Path, proto, data: bytes) -> OnnxPolicy:
    props = {p.key: p.value for p in proto.metadata_props}
    if METADATA_KEY not in props:
        raise _fail(
            path,
            f"an ONNX model without pilotclone metadata (metadata_props[{METADATA_KEY!r}]); not "
            "a policy exported by pilotclone. Export one with "
            "`pilotclone export --policy CKPT --onnx FILE.onnx`",
        )
    try:
        meta = json.loads(props[METADATA_KEY])
    except (json.JSONDecodeError, RecursionError) as e:
        raise _fail(path, f"pilotclone metadata is not valid JSON ({e})") from None
    _check_meta(path, meta)
    unknown = set(meta["config"]) - PolicyConfig.field_names()
    if unknown:
        raise _fail(path, f"config has options this pilotclone does not know: {sorted(unknown)}")
    try:
        config = PolicyConfig(**meta["config"])
    except (TypeError, ValueError) as e:
        raise _fail(path, f"invalid config in the ONNX policy ({e})") from None
    feats = tuple(meta["features"])
    current = FEATURE_SETS.get(config.feature_set) if isinstance(config.feature_set, str) else None
    if current is None or tuple(current) != feats:
        raise _fail(
            path,
            f"exported for features {list(feats)}; this pilotclone's {config.feature_set!r} "
            f"is {list(current) if current else 'unknown'}",
        )
    _check_signature(path, proto, config.window, len(feats))
    try:
        context = _decode(meta["context"], {}, set())
        training = _decode(meta["training"], {}, set())
    except (ValueError, RecursionError) as e:
        raise _fail(path, f"damaged ONNX policy metadata ({e})") from None
    _check_content(path, meta, proto)
    opsets = [o.version for o in proto.opset_import if o.domain in ("", "ai.onnx")]
    return OnnxPolicy(
        path=path,
        config=config,
        features=feats,
        scaler=MinMaxScaler.from_dict(meta["scaler"]),
        model_bytes=data,
        aircraft=meta["aircraft"],
        context=context,
        training=training,
        opset=int(opsets[0]) if opsets else 0,
    )


def load_onnx_policy(path: str | Path) -> OnnxPolicy:
    """Read an exported policy; an :class:`OnnxPolicyError` names what is wrong with a file
    that is missing, not ONNX, not ours, of another format or data schema, for other
    features, or with another signature. onnxruntime loads the model once here, so a model
    it cannot run is refused at once."""
    import onnx
    from google.protobuf.message import DecodeError

    path = Path(path)
    if not path.is_file():
        raise _fail(path, "no such ONNX policy file")
    data = path.read_bytes()
    if (data[8:9] == b"{" and b'"__metadata__"' in data[:4096]) or data[:4] == b"PK\x03\x04":
        raise _fail(
            path,
            "a policy checkpoint (safetensors or pickle), not an ONNX model: give it under a "
            "name that does not end in .onnx, or export it with `pilotclone export --policy "
            "CKPT --onnx FILE.onnx`",
        )
    try:
        proto = onnx.load_model_from_string(data)
    except (DecodeError, ValueError, RuntimeError) as e:
        raise _fail(path, f"not an ONNX model ({type(e).__name__}: {e})") from None
    policy = _policy_from_proto(path, proto, data)
    policy.session(threads=1)  # a model onnxruntime cannot run fails here, not in flight
    return policy
