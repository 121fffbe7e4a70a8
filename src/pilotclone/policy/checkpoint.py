"""Policy checkpoints: weights, scaler, feature list, config, data schema — a file that flies.

On-disk format (format version 2): one `safetensors <https://github.com/huggingface/safetensors>`_
file. The tensors are the model's weights under their ``state_dict`` names; everything else
is JSON in the header metadata, under the single key ``"pilotclone"``::

    {"kind": "pilotclone-policy", "format_version": 2, "data_schema_version": ...,
     "config": {PolicyConfig}, "features": [...], "scaler": {"low": [...], "high": [...]},
     "aircraft": "f16", "context": {...}, "training": {...}, "members": 1,
     "weights": [state_dict names, in order], "extra": {...}}

``members`` is the number of networks the file flies as one (``pilotclone ensemble``): 1 for a
trained policy; N >= 2 for an ensemble (:class:`~pilotclone.policy.model.PolicyEnsemble`),
whose weights are named ``members.I.NAME`` and whose ``config`` is its first member's. A file
without the key (written before ensembles) holds one network.

``context`` is an open dictionary for the flight context the policy was trained in. ``extra``
holds what a caller adds (the training-resume state of ``last.pt``: optimiser state, RNG
states, epoch counters); tensors inside it are stored as tensors named ``@extra/N`` and
referenced from the JSON as ``{"__tensor__": "@extra/N"}``, tuples as ``{"__tuple__": [...]}``
and dictionaries with non-string keys as ``{"__items__": [[key, value], ...]}``.

Reading never unpickles: the header is JSON and the tensors are raw bytes, so a policy file
from someone else cannot run code. Pickled checkpoints of earlier pilotclone versions
(``torch.save``) are refused with a ``CheckpointError`` that says to retrain or to convert a
trusted file with ``convert_legacy_checkpoint`` (which unpickles with ``weights_only=True``
only).

Written atomically (temporary name, then rename). Loading checks that the file is complete,
of this format version, of the same data schema, that its metadata has every key with the
right type, that its feature list is the one this version computes for its feature set and
that the weights fit the config, and names the mismatch otherwise.

**Content hash.** safetensors has no checksum, so the metadata also records
``"content_sha256"``: the sha256 of the metadata JSON without that key (keys sorted), of the
header's tensor table (names, dtypes, shapes, offsets; keys sorted) and of every byte after
the header (the tensors). Loading recomputes it once the file has passed the checks above and
refuses a file whose hash does not match (:class:`CheckpointContentError`): one bit flipped
in the weights is refused, not flown. A checkpoint written before pilotclone recorded the
hash has none: it still loads, with an :class:`UnsealedCheckpointWarning` (saving it again,
or ``pilotclone convert-checkpoint``'s output, seals it).
"""

from __future__ import annotations

import hashlib
import json
import pickle
import struct
import warnings
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import safetensors
import safetensors.torch
import torch

from pilotclone.atomic import atomic_path
from pilotclone.data.features import FEATURE_SETS
from pilotclone.data.files import SCHEMA_VERSION as DATA_SCHEMA_VERSION
from pilotclone.data.windows import MinMaxScaler
from pilotclone.errors import PilotcloneError
from pilotclone.policy.model import NETWORKS, PolicyConfig, build_model, network_of

FORMAT_VERSION = 2
"""Version of the on-disk checkpoint format; version 1 was a pickle (``torch.save``)."""
LEGACY_FORMAT_VERSION = 1
KIND = "pilotclone-policy"
METADATA_KEY = "pilotclone"
EXTRA_TENSOR_PREFIX = "@extra/"
CONTENT_HASH_KEY = "content_sha256"
"""Metadata key of the file's content hash (see the module's doc)."""
_MAX_HEADER = 100_000_000  # safetensors' own limit on the JSON header
# Keys of the metadata JSON written by save_checkpoint; ``extra`` may not reuse them.
_RESERVED = frozenset(
    {
        "kind",
        "format_version",
        "data_schema_version",
        "config",
        "features",
        "scaler",
        "aircraft",
        "context",
        "training",
        "weights",
        "members",
        "extra",
        "state_dict",
        "_path",
        CONTENT_HASH_KEY,
    }
)
_TAGS = ("__tensor__", "__tuple__", "__items__")


class CheckpointError(PilotcloneError, ValueError):
    """A checkpoint that is missing, truncated, of another schema, or for other features."""


class CheckpointContentError(CheckpointError):
    """A checkpoint whose content hash does not match its bytes: changed or damaged after it
    was written."""


class UnsealedCheckpointWarning(UserWarning):
    """A checkpoint without a content hash (written before pilotclone recorded one): a change
    to its weights cannot be detected."""


@dataclass
class PolicyCheckpoint:
    """What a policy file holds: enough to fly without the training run.

    ``context`` is the flight context the policy was trained in (aircraft, centre of
    gravity, sample period, control mode, expert...); it is stored and returned as given and
    must be JSON-able (strings, numbers, booleans, None, lists, tuples, dictionaries).
    """

    config: PolicyConfig
    features: tuple[str, ...]
    scaler: MinMaxScaler
    state_dict: dict[str, torch.Tensor]
    aircraft: str = "f16"
    training: dict[str, Any] = field(default_factory=dict)
    context: dict[str, Any] = field(default_factory=dict)
    #: networks flown as one (1: a trained policy; >= 2: an ensemble)
    members: int = 1

    def build(self):
        """The model with these weights, in eval mode: a ``CompositeLSTMAutoencoder``, or a
        ``PolicyEnsemble`` when the file holds several members."""
        model = build_model(len(self.features), self.config, self.members)
        model.load_state_dict(self.state_dict)
        model.eval()
        return model


# --- nested values <-> JSON + tensors ------------------------------------------------------


def _encode(obj: Any, tensors: dict[str, torch.Tensor], where: str) -> Any:
    """``obj`` as JSON-able data; its tensors are moved into ``tensors`` and referenced."""
    if isinstance(obj, torch.Tensor):
        name = f"{EXTRA_TENSOR_PREFIX}{len(tensors)}"
        tensors[name] = obj
        return {"__tensor__": name}
    if isinstance(obj, dict):
        if all(isinstance(k, str) for k in obj) and not any(t in obj for t in _TAGS):
            return {k: _encode(v, tensors, f"{where}.{k}") for k, v in obj.items()}
        return {
            "__items__": [
                [_encode(k, tensors, where), _encode(v, tensors, f"{where}[{k!r}]")]
                for k, v in obj.items()
            ]
        }
    if isinstance(obj, tuple):
        return {"__tuple__": [_encode(v, tensors, f"{where}[{i}]") for i, v in enumerate(obj)]}
    if isinstance(obj, list):
        return [_encode(v, tensors, f"{where}[{i}]") for i, v in enumerate(obj)]
    if obj is None or isinstance(obj, bool | int | str):
        return obj
    if isinstance(obj, float):
        return float(obj)  # numpy float64 is a float; store the plain float
    raise TypeError(f"checkpoint {where}: cannot store a {type(obj).__name__} ({obj!r})")


def _decode(obj: Any, tensors: dict[str, torch.Tensor], used: set[str]) -> Any:
    """Inverse of ``_encode``; raises ``ValueError`` for a reference to a missing tensor."""
    if isinstance(obj, list):
        return [_decode(v, tensors, used) for v in obj]
    if not isinstance(obj, dict):
        return obj
    if set(obj) == {"__tensor__"}:
        name = obj["__tensor__"]
        if not isinstance(name, str) or not name.startswith(EXTRA_TENSOR_PREFIX):
            raise ValueError(f"bad tensor reference {name!r}")
        if name not in tensors:
            raise ValueError(f"metadata refers to tensor {name!r}, which the file lacks")
        used.add(name)
        return tensors[name]
    if set(obj) == {"__tuple__"} and isinstance(obj["__tuple__"], list):
        return tuple(_decode(v, tensors, used) for v in obj["__tuple__"])
    if set(obj) == {"__items__"} and isinstance(obj["__items__"], list):
        out = {}
        for pair in obj["__items__"]:
            if not (isinstance(pair, list) and len(pair) == 2):
                raise ValueError(f"bad dictionary item {pair!r}")
            key = _decode(pair[0], tensors, used)
            try:
                out[key] = _decode(pair[1], tensors, used)
            except TypeError:  # an unhashable key
                raise ValueError(f"bad dictionary key {pair[0]!r}") from None
        return out
    return {k: _decode(v, tensors, used) for k, v in obj.items()}


# --- writing -------------------------------------------------------------------------------


def _plain_tensor(t: torch.Tensor) -> torch.Tensor:
    """A CPU, contiguous tensor of its own (safetensors refuses shared or strided storage)."""
    return t.detach().to("cpu").contiguous().clone()


def save_checkpoint(ckpt: PolicyCheckpoint, path: str | Path, extra: dict | None = None) -> Path:
    """Write ``ckpt`` (and ``extra``, a dictionary of JSON-able values and tensors) to
    ``path`` atomically as a safetensors file; returns ``path``."""
    path = Path(path)
    extra = dict(extra or {})
    clash = sorted(set(extra) & _RESERVED)
    if clash:
        raise ValueError(f"checkpoint extra may not use the reserved keys {clash}")
    names = list(ckpt.state_dict)
    bad = [n for n in names if not isinstance(n, str) or n.startswith(EXTRA_TENSOR_PREFIX)]
    if bad:
        raise ValueError(f"checkpoint weights may not be named {bad}")
    tensors = {n: _plain_tensor(ckpt.state_dict[n]) for n in names}
    extra_tensors: dict[str, torch.Tensor] = {}
    meta = {
        "kind": KIND,
        "format_version": FORMAT_VERSION,
        "data_schema_version": DATA_SCHEMA_VERSION,
        "config": ckpt.config.to_dict(),
        "features": list(ckpt.features),
        "scaler": ckpt.scaler.to_dict(),
        "aircraft": ckpt.aircraft,
        "context": _encode(dict(ckpt.context), extra_tensors, "context"),
        "training": _encode(dict(ckpt.training), extra_tensors, "training"),
        "members": ckpt.members,
        "weights": names,
        "extra": _encode(extra, extra_tensors, "extra"),
    }
    tensors.update({k: _plain_tensor(v) for k, v in extra_tensors.items()})
    # the tensors' bytes and table do not depend on the metadata: lay the file out once to
    # hash them, then write it with the hash in its metadata
    draft = safetensors.torch.save(tensors, metadata={METADATA_KEY: json.dumps(meta)})
    table, payload = _table_and_payload(draft)
    meta[CONTENT_HASH_KEY] = content_sha256(meta, table, payload)
    header = json.dumps(meta, separators=(",", ":"))
    data = safetensors.torch.save(tensors, metadata={METADATA_KEY: header})
    if _table_and_payload(data) != (table, payload):  # safetensors laid them out otherwise
        raise RuntimeError("safetensors laid the tensors out differently on a second save")
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return path


# --- the content hash ----------------------------------------------------------------------


def _canonical(obj: Any) -> bytes:
    return json.dumps(obj, sort_keys=True, separators=(",", ":")).encode("utf-8")


def content_sha256(meta: dict[str, Any], table: dict[str, Any], payload: bytes) -> str:
    """The content hash of a checkpoint: sha256 of its metadata JSON without
    :data:`CONTENT_HASH_KEY`, of its tensor table and of its tensor bytes (each canonical:
    keys sorted, no spaces; NUL between them)."""
    h = hashlib.sha256()
    h.update(_canonical({k: v for k, v in meta.items() if k != CONTENT_HASH_KEY}))
    h.update(b"\0")
    h.update(_canonical(table))
    h.update(b"\0")
    h.update(payload)
    return h.hexdigest()


def _table_and_payload(data: bytes) -> tuple[dict[str, Any], bytes]:
    """A safetensors file's tensor table (its header less ``__metadata__``) and the bytes
    after its header."""
    (n,) = struct.unpack("<Q", data[:8])
    header = json.loads(data[8 : 8 + n].decode("utf-8"))
    return {k: v for k, v in header.items() if k != "__metadata__"}, data[8 + n :]


def _check_content(path: Path, meta: dict[str, Any], data: bytes) -> None:
    """Refuse a file whose content hash does not match; warn about one without a hash."""
    recorded = meta.get(CONTENT_HASH_KEY)
    if recorded is None:
        warnings.warn(
            f"{path}: a checkpoint without a content hash (written before pilotclone recorded "
            "one): a change to its weights cannot be detected; save it again to seal it",
            UnsealedCheckpointWarning,
            stacklevel=3,
        )
        return
    table, payload = _table_and_payload(data)
    actual = content_sha256(meta, table, payload)
    if recorded != actual:
        raise CheckpointContentError(
            f"{path}: its content hash does not match: the file records {CONTENT_HASH_KEY} "
            f"{str(recorded)[:16]}..., its metadata, tensor table and weights hash to "
            f"{actual[:16]}...; the file was changed or damaged after it was written (a "
            "flipped bit in its weights?): do not fly it; copy it again or write it again "
            "(a training run: resume it or train again)"
        )


# --- reading -------------------------------------------------------------------------------


def checkpoint_file(path: str | Path) -> Path:
    """The checkpoint file ``path`` names: itself, or a run folder's ``checkpoints/best.pt``
    (a clear error when the folder has none)."""
    return _resolve(path)


def _resolve(path: str | Path) -> Path:
    path = Path(path)
    if path.is_dir():
        best = path / "checkpoints" / "best.pt"
        if not best.is_file():
            raise CheckpointError(f"{path}: a training run folder without checkpoints/best.pt")
        path = best
    if not path.is_file():
        raise CheckpointError(f"{path}: no such checkpoint file")
    return path


def _looks_pickled(data: bytes) -> bool:
    """A ``torch.save`` file: a zip archive, or a bare pickle (protocol 2 to 5: 0x80, then
    the protocol). A safetensors file starts with its header length, which is at most
    ``_MAX_HEADER``; a pickle's first eight bytes read as a far larger number."""
    if data[:4] == b"PK\x03\x04":
        return True
    if len(data) < 8 or data[0] != 0x80 or not 2 <= data[1] <= 5:
        return False
    return struct.unpack("<Q", data[:8])[0] > _MAX_HEADER


def _legacy_error(path: Path) -> CheckpointError:
    return CheckpointError(
        f"{path}: a pickled checkpoint (torch.save), the format of pilotclone before "
        f"checkpoint format {FORMAT_VERSION}; it is not read, since unpickling a file can "
        "run code. Retrain the policy, or, if you trust where the file came from, convert it: "
        f"`pilotclone convert-checkpoint {str(path)!r} NEW.pt` (from Python: "
        "pilotclone.policy.checkpoint.convert_legacy_checkpoint)"
    )


def _header_metadata(path: Path, data: bytes) -> dict[str, str]:
    """The safetensors header's ``__metadata__``; a clear error if it cannot be read."""
    if len(data) < 8:
        raise CheckpointError(
            f"{path}: truncated or not a pilotclone checkpoint ({len(data)} bytes)"
        )
    (n,) = struct.unpack("<Q", data[:8])
    header = None
    if 2 <= n <= _MAX_HEADER and n > len(data) - 8 and not _looks_pickled(data):
        raise CheckpointError(
            f"{path}: truncated or not a pilotclone checkpoint (its safetensors header alone "
            f"is {n + 8} bytes, the file has {len(data)}; a cut file, or its first bytes "
            "damaged): write it again (a training run: resume it or train again)"
        )
    if 2 <= n <= min(_MAX_HEADER, len(data) - 8):
        try:
            header = json.loads(data[8 : 8 + n].decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError, RecursionError):
            header = None
    if not isinstance(header, dict):
        if _looks_pickled(data):
            raise _legacy_error(path)
        raise CheckpointError(
            f"{path}: truncated or not a pilotclone checkpoint (no readable safetensors header)"
        )
    meta = header.get("__metadata__")
    if not isinstance(meta, dict) or METADATA_KEY not in meta:
        raise CheckpointError(
            f"{path}: a safetensors file without pilotclone metadata "
            f"(__metadata__[{METADATA_KEY!r}]); not a pilotclone policy checkpoint"
        )
    return meta


def _described_size(data: bytes) -> int | None:
    """The file size a safetensors header describes (8 + header + the tensors' bytes), or
    None when the header's tensor entries cannot be read (the loader then says why)."""
    (n,) = struct.unpack("<Q", data[:8])
    try:
        header = json.loads(data[8 : 8 + n].decode("utf-8"))
        ends = [v["data_offsets"][1] for k, v in header.items() if k != "__metadata__"]
        return 8 + n + max(ends, default=0)
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError, AttributeError,
            KeyError, IndexError, TypeError, ValueError):  # fmt: skip
        return None


def _check_meta(path: Path, meta: Any) -> None:
    """Kind, versions, and that every key is there with the right type."""
    if not isinstance(meta, dict):
        raise CheckpointError(f"{path}: pilotclone metadata is not a JSON object")
    if meta.get("kind") != KIND:
        raise CheckpointError(
            f"{path}: not a pilotclone policy checkpoint (kind {meta.get('kind')!r})"
        )
    if meta.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(
            f"{path}: checkpoint format version {meta.get('format_version')!r}, this "
            f"pilotclone reads version {FORMAT_VERSION}"
        )
    if meta.get("data_schema_version") != DATA_SCHEMA_VERSION:
        raise CheckpointError(
            f"{path}: trained on data schema version {meta.get('data_schema_version')!r}, "
            f"this pilotclone writes version {DATA_SCHEMA_VERSION}"
        )
    types = {
        "config": dict,
        "features": list,
        "scaler": dict,
        "aircraft": str,
        "context": dict,
        "training": dict,
        "weights": list,
        "extra": dict,
    }
    missing = [k for k in types if k not in meta]
    if missing:
        raise CheckpointError(f"{path}: checkpoint metadata lacks {missing}")
    for k, t in types.items():
        if not isinstance(meta[k], t):
            raise CheckpointError(
                f"{path}: checkpoint metadata {k!r} is a {type(meta[k]).__name__}, "
                f"expected a {t.__name__}"
            )
    members = meta.get("members", 1)
    if not (isinstance(members, int) and not isinstance(members, bool) and members >= 1):
        raise CheckpointError(
            f"{path}: checkpoint metadata 'members' is {members!r}, expected an integer >= 1"
        )
    for k in ("features", "weights"):
        if not all(isinstance(x, str) for x in meta[k]):
            raise CheckpointError(f"{path}: checkpoint metadata {k!r} is not a list of names")
    n = len(meta["features"])
    sc = meta["scaler"]
    for k in ("low", "high"):
        v = sc.get(k)
        ok = isinstance(v, list) and all(
            isinstance(x, int | float) and not isinstance(x, bool) for x in v
        )
        if not ok or len(v) != n:
            raise CheckpointError(
                f"{path}: checkpoint scaler {k!r} is not a list of {n} numbers (one per feature)"
            )


def read_blob(path: str | Path) -> dict[str, Any]:
    """The checkpoint as a dictionary, with clear errors for missing or damaged files.

    Keys: those of the metadata JSON (``kind``, ``format_version``, ``config``, ...),
    ``state_dict`` (the weights), each key of ``extra`` at the top level (tensors and tuples
    restored), and ``_path`` (the file read; a run folder means its ``checkpoints/best.pt``).
    Nothing is unpickled. The content hash is checked last (see the module's doc).
    """
    blob, meta, data = _read_blob(path)
    _check_content(Path(blob["_path"]), meta, data)
    return blob


def _read_blob(path: str | Path) -> tuple[dict[str, Any], dict[str, Any], bytes]:
    """:func:`read_blob` before its content check, with the metadata and the file's bytes."""
    path = _resolve(path)
    data = path.read_bytes()
    raw = _header_metadata(path, data)
    try:
        meta = json.loads(raw[METADATA_KEY])
    except (TypeError, json.JSONDecodeError, RecursionError) as e:
        raise CheckpointError(f"{path}: pilotclone metadata is not valid JSON ({e})") from None
    _check_meta(path, meta)
    described = _described_size(data)
    if described is not None and len(data) < described:
        raise CheckpointError(
            f"{path}: truncated or not a pilotclone checkpoint (its header describes "
            f"{described} bytes, the file has {len(data)}): write it again (a training run: "
            "resume it or train again)"
        )
    if described is not None and len(data) > described:
        raise CheckpointError(
            f"{path}: damaged: {len(data) - described} bytes after the {described} its header "
            "describes (appended to, or overwritten by a longer file): write it again (a "
            "training run: resume it or train again)"
        )
    try:
        tensors = safetensors.torch.load(data)
    except (safetensors.SafetensorError, ValueError, RuntimeError, OSError) as e:
        raise CheckpointError(
            f"{path}: truncated or not a pilotclone checkpoint ({type(e).__name__}: {e})"
        ) from None
    weights = meta["weights"]
    missing = [n for n in weights if n not in tensors]
    if missing:
        raise CheckpointError(f"{path}: the metadata lists weights the file lacks: {missing}")
    used: set[str] = set()
    try:
        decoded = {k: _decode(meta[k], tensors, used) for k in ("context", "training", "extra")}
    except (ValueError, RecursionError) as e:
        raise CheckpointError(f"{path}: damaged checkpoint metadata ({e})") from None
    stray = sorted(set(tensors) - set(weights) - used)
    if stray:
        raise CheckpointError(f"{path}: tensors the metadata does not account for: {stray}")
    clash = sorted(set(decoded["extra"]) & _RESERVED)
    if clash:
        raise CheckpointError(f"{path}: checkpoint extra uses reserved keys {clash}")
    blob = {k: v for k, v in meta.items() if k != "extra"}
    blob.update(context=decoded["context"], training=decoded["training"])
    blob["state_dict"] = {n: tensors[n] for n in weights}
    blob.update(decoded["extra"])
    blob["_path"] = str(path)
    if CONTENT_HASH_KEY in meta and not isinstance(meta[CONTENT_HASH_KEY], str):
        raise CheckpointError(f"{path}: checkpoint metadata {CONTENT_HASH_KEY!r} is not a string")
    return blob, meta, data


def load_checkpoint(path: str | Path, *, feature_set: str | None = None) -> PolicyCheckpoint:
    """Load a checkpoint file, or a training run folder's best checkpoint. The structure is
    checked first (each problem named), the content hash last."""
    blob, meta, data = _read_blob(path)
    where = blob["_path"]
    unknown = set(blob["config"]) - PolicyConfig.field_names()
    if unknown:
        raise CheckpointError(
            f"{where}: config has options this pilotclone does not know: {sorted(unknown)}"
        )
    try:
        config = PolicyConfig(**blob["config"])
    except (TypeError, ValueError) as e:
        raise CheckpointError(f"{where}: invalid config in checkpoint ({e})") from None
    feats = tuple(blob["features"])
    if feature_set is not None and feature_set != config.feature_set:
        raise CheckpointError(
            f"{where}: trained on feature set {config.feature_set!r}, asked for {feature_set!r}"
        )
    current = FEATURE_SETS.get(config.feature_set) if isinstance(config.feature_set, str) else None
    if current is None or tuple(current) != feats:
        raise CheckpointError(
            f"{where}: trained on features {list(feats)}; this pilotclone's "
            f"{config.feature_set!r} is {list(current) if current else 'unknown'}"
        )
    members = blob.get("members", 1)
    held = network_of(blob["state_dict"])
    if held is not None and held != config.network:
        raise CheckpointError(
            f"{where}: holds the weights of network {held!r} but its config says "
            f"{config.network!r}; the file is damaged or was edited (networks: "
            f"{', '.join(NETWORKS)})"
        )
    try:
        build_model(len(feats), config, members).load_state_dict(blob["state_dict"])
    except RuntimeError as e:
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise CheckpointError(f"{where}: the weights do not fit the config ({first})") from None
    _check_content(Path(where), meta, data)
    return PolicyCheckpoint(
        config=config,
        features=feats,
        scaler=MinMaxScaler.from_dict(blob["scaler"]),
        state_dict=blob["state_dict"],
        aircraft=blob["aircraft"],
        training=blob["training"],
        context=blob["context"],
        members=members,
    )


# --- earlier, pickled checkpoints ----------------------------------------------------------

_LEGACY_KEYS = frozenset(
    {
        "kind",
        "schema_version",
        "data_schema_version",
        "config",
        "features",
        "scaler",
        "state_dict",
        "aircraft",
        "training",
    }
)


def _is_safetensors(path: Path) -> bool:
    """Whether ``path`` starts as a safetensors file: an 8-byte little-endian header length
    that fits the file, then a JSON object."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(9)
            size = path.stat().st_size
    except OSError:
        return False
    if len(head) < 9:
        return False
    (n,) = struct.unpack("<Q", head[:8])
    return 0 < n <= size - 8 and head[8:9] == b"{"


def convert_legacy_checkpoint(src: str | Path, dst: str | Path) -> Path:
    """Rewrite a pickled (``torch.save``, format 1) checkpoint ``src`` as format 2 at ``dst``.

    ``src`` is unpickled with ``torch.load(weights_only=True)``, PyTorch's restricted
    unpickler that builds only tensors and plain containers and refuses any other object, so
    a crafted file is refused rather than run; still, convert only files you trust. The
    training-resume state of a ``last.pt`` (optimiser and RNG state) is carried over, so a
    converted run can be resumed. Returns ``dst``.
    """
    src = Path(src)
    if _is_safetensors(src):
        raise CheckpointError(
            f"{src}: not converted: already a safetensors checkpoint (format "
            f"{FORMAT_VERSION}); load it as it is"
        )
    try:
        blob = torch.load(src, map_location="cpu", weights_only=True)
    except (  # a damaged zip reads as KeyError, a damaged pickle as any of the others
        pickle.UnpicklingError,
        zipfile.BadZipFile,
        RuntimeError,
        EOFError,
        OSError,
        KeyError,
        ValueError,
        TypeError,
        AttributeError,
        IndexError,
    ) as e:
        raise CheckpointError(
            f"{src}: not converted: not a readable pickled checkpoint, or it holds objects "
            f"other than tensors and plain data ({type(e).__name__})"
        ) from None
    if not isinstance(blob, dict) or blob.get("kind") != KIND:
        raise CheckpointError(f"{src}: not converted: not a pilotclone policy checkpoint")
    if blob.get("schema_version") != LEGACY_FORMAT_VERSION:
        raise CheckpointError(
            f"{src}: not converted: checkpoint schema version {blob.get('schema_version')!r}, "
            f"expected {LEGACY_FORMAT_VERSION}"
        )
    if blob.get("data_schema_version") != DATA_SCHEMA_VERSION:
        raise CheckpointError(
            f"{src}: not converted: trained on data schema version "
            f"{blob.get('data_schema_version')!r}, this pilotclone writes version "
            f"{DATA_SCHEMA_VERSION}"
        )
    try:
        ckpt = PolicyCheckpoint(
            config=PolicyConfig(**blob["config"]),
            features=tuple(blob["features"]),
            scaler=MinMaxScaler.from_dict(blob["scaler"]),
            state_dict=dict(blob["state_dict"]),
            aircraft=blob.get("aircraft", "f16"),
            training=dict(blob.get("training", {})),
        )
    except (KeyError, TypeError, ValueError) as e:
        raise CheckpointError(f"{src}: not converted: damaged checkpoint ({e!r})") from None
    extra = {k: v for k, v in blob.items() if k not in _LEGACY_KEYS}
    try:
        save_checkpoint(ckpt, dst, extra)
    except (TypeError, ValueError) as e:
        raise CheckpointError(f"{src}: not converted: {e}") from None
    return Path(dst)
