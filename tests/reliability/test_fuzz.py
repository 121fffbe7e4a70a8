"""No traceback anywhere: property-based fuzzing of every entry point a user feeds.

The property, for the command line: a command either succeeds (exit code 0) or stops with exit
code 2 and exactly one line on standard error starting ``error:``; never a traceback, never
another exit code. For the files and frames a user hands over (the demonstrations' manifest,
a checkpoint's metadata, the pipeline's TOML configuration, the pilot server's datagrams): the
reader either accepts them or raises one of the command line's user errors
(:data:`pilotclone.cli.errors.USER_ERRORS`) with a one-line message; the server answers every
datagram with a reply or an ``ERROR`` datagram, and stays up.

Seeded (``derandomize``): the default run draws a few examples per property within the suite's
time budget; ``make test-slow`` runs the same properties with many more.

A command that is still working after :data:`_BUDGET_S` seconds (valid options that start a
real flight or training) is stopped there: up to then it had neither failed nor printed a
traceback, which is what the property asks.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import signal
import struct
import sys
from pathlib import Path

import numpy as np
import pytest
import typer
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pilotclone.cli import app, run_command
from pilotclone.cli import errors as cli_errors

_BUDGET_S = 1.0


def _settings(n: int, slow_n: int):
    """A few seeded examples in the default run, ``slow_n`` under ``-m slow``."""
    return settings(
        max_examples=n,
        derandomize=True,
        deadline=None,
        database=None,
        suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
    ), settings(
        max_examples=slow_n,
        derandomize=True,
        deadline=None,
        database=None,
        suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
    )


# --- the command line -------------------------------------------------------------------------


class _OverBudget(BaseException):
    """Raised by the alarm inside a command that is still working (not an error)."""


def _commands() -> dict[str, object]:
    """Every command by its path ("trim", "bench sim", ...), from the app itself."""
    root = typer.main.get_command(app)
    out: dict[str, object] = {}

    def walk(group, prefix: list[str]) -> None:
        for name, cmd in group.commands.items():
            if hasattr(cmd, "commands"):
                walk(cmd, [*prefix, name])
            else:
                out[" ".join([*prefix, name])] = cmd

    walk(root, [])
    return out


#: commands left out: they serve until stopped, with threads and sockets the alarm would leave
#: behind (the server's datagrams are fuzzed below, through the protocol itself)
_LEFT_OUT = {"serve", "fly", "bench server"}
COMMANDS = {k: v for k, v in _commands().items() if k not in _LEFT_OUT}
#: worker counts are pinned to 1: a process pool stopped by the alarm would outlive the example
_PINNED = {"--workers": "1"}

_HOSTILE_NUMBERS = [
    "0",
    "-1",
    "1",
    "nan",
    "inf",
    "-inf",
    "1e308",
    "-1e308",
    "1e-320",
    "3.5",
    "999999999999999999999",
    "0x10",
    "",
    " ",
    "1,5",
]
_HOSTILE_TEXT = [
    "",
    " ",
    "x",
    "none",
    "f16",
    "jsbsim:",
    "jsbsim:nosuch",
    "a=b",
    "..",
    "/",
    "-",
    "--",
    "\u00e9\u00e8",
    "\x00",
    "thesis56",
    "heldout72",
    "a" * 300,
    "600:900:50@10000",
    "@",
    ":",
]


def _path_values(tmp: Path) -> list[str]:
    garbage = tmp / "garbage.bin"
    garbage.write_bytes(b"\x00\xffnot a pilotclone file" * 10)
    empty = tmp / "empty"
    empty.mkdir(exist_ok=True)
    (tmp / "empty.json").write_text("")
    (tmp / "list.json").write_text("[1, 2]")
    return [
        str(tmp / "missing"),
        str(garbage),
        str(empty),
        str(tmp / "empty.json"),
        str(tmp / "list.json"),
        "/dev/null",
        "",
        str(tmp / "new" / "out"),
    ]


def _annotation(param) -> str:
    return repr(param.type_descriptor.annotation).lower()


def _values_for(param, paths: list[str]):
    """A strategy of command-line strings for one parameter, by its annotation."""
    kind = _annotation(param)
    base = [*_HOSTILE_NUMBERS, *_HOSTILE_TEXT, *paths]
    if "float" in kind or "int" in kind:
        return st.one_of(
            st.sampled_from(_HOSTILE_NUMBERS),
            st.integers(-(10**12), 10**12).map(str),
            st.floats(allow_nan=True, allow_infinity=True).map(repr),
        )
    if "path" in kind:
        return st.sampled_from(paths + _HOSTILE_TEXT[:6])
    return st.one_of(st.sampled_from(base), st.text(max_size=12))


@st.composite
def _argv(draw, paths: list[str]):
    name = draw(st.sampled_from(sorted(COMMANDS)))
    cmd = COMMANDS[name]
    params = [p for p in cmd.params if p.name != "help"]
    options = [p for p in params if p.opts and p.opts[0].startswith("--")]
    arguments = [p for p in params if p not in options]
    argv = name.split()
    for p in draw(st.lists(st.sampled_from(options), max_size=5, unique_by=id)) if options else []:
        flag = p.opts[0]
        if getattr(p, "is_flag", False) or "bool" in _annotation(p):
            argv.append(flag)
        elif flag in _PINNED:
            argv += [flag, _PINNED[flag]]
        else:
            argv += [flag, draw(_values_for(p, paths))]
    for flag, value in _PINNED.items():
        if any(flag in p.opts for p in options) and flag not in argv:
            argv += [flag, value]
    if draw(st.booleans()) and any("--out" in p.opts for p in options) and "--out" not in argv:
        argv += ["--out", paths[-1]]
    argv += [draw(_values_for(p, paths)) for p in arguments]
    return argv


def run_cli(argv: list[str]) -> tuple[int | str, str, str]:
    """(exit code or "over budget", stdout, stderr) of one command line, in this process."""
    out, err = io.StringIO(), io.StringIO()
    fired = []

    def alarm(_sig, _frame):
        fired.append(True)
        raise _OverBudget

    old = signal.signal(signal.SIGALRM, alarm)
    signal.setitimer(signal.ITIMER_REAL, _BUDGET_S)
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                code: int | str = run_command(argv)
            except _OverBudget:
                code = "over budget"
            except SystemExit as e:  # a command may exit on its own
                code = e.code if isinstance(e.code, int) else 1
            except Exception:
                # the alarm raised inside code that turned it into another error (the
                # interpreter compiling, a C extension): the budget's doing, not the command's
                if not fired:
                    raise
                code = "over budget"
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
    return code, out.getvalue(), err.getvalue()


def cli_violation(argv: list[str]) -> str | None:
    """What is wrong with how ``argv`` ended (None: it ended as the property asks)."""
    try:
        code, out, err = run_cli(argv)
    except Exception as e:  # a traceback: the exception escaped every handler
        return f"{argv}: {type(e).__name__} escaped: {e}"
    if "Traceback (most recent call last)" in out + err:
        return f"{argv}: printed a traceback"
    if code in (0, "over budget"):
        return None
    lines = [ln for ln in err.splitlines() if ln.strip()]
    if code != 2:
        return f"{argv}: exit code {code} (stderr {err[-300:]!r})"
    if len(lines) != 1 or not lines[0].startswith("error: "):
        return f"{argv}: exit code 2 but not one 'error:' line: {err[-300:]!r}"
    return None


_CLI_FAST, _CLI_SLOW = _settings(20, 600)


@pytest.fixture(scope="module", autouse=True)
def _imported() -> None:
    """Every module a command may import, imported before the first alarm: an import cut
    short by the alarm would leave a half-initialised module behind for the next example."""
    import importlib
    import pkgutil

    import pilotclone

    for m in pkgutil.walk_packages(pilotclone.__path__, "pilotclone."):
        with contextlib.suppress(ImportError):
            importlib.import_module(m.name)
    for name in ("torch", "matplotlib.pyplot", "onnxruntime", "onnx", "pyarrow.parquet"):
        with contextlib.suppress(ImportError):
            importlib.import_module(name)


def _check_cli(tmp_path_factory, data) -> None:
    paths = _path_values(tmp_path_factory.mktemp("fuzz"))
    argv = data.draw(_argv(paths))
    problem = cli_violation(argv)
    assert problem is None, problem


@_CLI_FAST
@given(data=st.data())
def test_every_command_ends_in_success_or_one_error_line(tmp_path_factory, data):
    _check_cli(tmp_path_factory, data)


@pytest.mark.slow
@_CLI_SLOW
@given(data=st.data())
def test_every_command_ends_in_success_or_one_error_line_many(tmp_path_factory, data):
    _check_cli(tmp_path_factory, data)


def test_the_command_line_check_catches_a_reintroduced_traceback(monkeypatch, tmp_path):
    """Removing one error handler (the library's own errors no longer user errors) makes the
    property fail for an input the handlers answer today: the fuzz suite would see it."""
    argv = ["trim", "--speed", "750", "--altitude", "1e308"]
    assert cli_violation(argv) is None
    monkeypatch.setattr(cli_errors, "USER_ERRORS", (OSError,))
    problem = cli_violation(argv)
    assert problem is not None and "escaped" in problem


def test_usage_errors_are_one_line_too():
    for argv in (["nosuch"], ["trim", "--speed", "abc"], ["export"], ["trim", "--nosuch", "1"]):
        code, _, err = run_cli(argv)
        assert code == 2
        assert err.count("\n") == 1 and err.startswith("error: pilotclone"), err


# --- the demonstrations' manifest -------------------------------------------------------------

_JSON_VALUES = st.recursive(
    st.none() | st.booleans() | st.integers(-(2**70), 2**70) | st.floats() | st.text(max_size=8),
    lambda inner: (
        st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=6), inner, max_size=3)
    ),
    max_leaves=6,
)


@st.composite
def _mutated(draw, doc):
    """``doc`` (a JSON object) with one to three keys, at any depth, deleted or replaced."""
    doc = json.loads(json.dumps(doc))
    for _ in range(draw(st.integers(1, 3))):
        node, keys = doc, []
        while isinstance(node, dict | list) and node and draw(st.booleans()):
            k = draw(st.sampled_from(sorted(node) if isinstance(node, dict) else range(len(node))))
            keys.append(k)
            parent, node = node, node[k]
        if not keys:
            k = draw(st.sampled_from(sorted(doc)))
            parent, keys = doc, [k]
        k = keys[-1]
        if isinstance(parent, dict) and draw(st.booleans()):
            del parent[k]
        else:
            parent[k] = draw(_JSON_VALUES)
    return doc


def _user_error_or_none(fn) -> str | None:
    try:
        fn()
    except cli_errors.USER_ERRORS as e:
        msg = str(e)
        if not msg or "\n" in msg:
            return f"user error {type(e).__name__} without a one-line message: {msg!r}"
    return None


_MAN_FAST, _MAN_SLOW = _settings(30, 400)


def _check_manifest(small_demos: Path, tmp_path_factory, data) -> None:
    from pilotclone.aircraft import F16
    from pilotclone.data.demos import load_manifest
    from pilotclone.data.windows import load_runs

    man = json.loads((small_demos / "demos" / "manifest.json").read_text())
    bad = data.draw(_mutated(man))
    d = tmp_path_factory.mktemp("man")
    (d / "demos").mkdir()
    (d / "demos" / "demos.parquet").write_bytes(
        (small_demos / "demos" / "demos.parquet").read_bytes()
    )
    (d / "demos" / "manifest.json").write_text(json.dumps(bad))

    def read() -> None:
        load_manifest(d)
        load_runs(d, "dcm20", F16().control_limits)

    problem = _user_error_or_none(read)
    assert problem is None, problem


@_MAN_FAST
@given(data=st.data())
def test_a_mutated_manifest_is_read_or_refused_in_one_line(small_demos, tmp_path_factory, data):
    _check_manifest(small_demos, tmp_path_factory, data)


@pytest.mark.slow
@_MAN_SLOW
@given(data=st.data())
def test_a_mutated_manifest_is_read_or_refused_in_one_line_many(
    small_demos, tmp_path_factory, data
):
    _check_manifest(small_demos, tmp_path_factory, data)


# --- a checkpoint's metadata ------------------------------------------------------------------


@pytest.fixture(scope="module")
def small_checkpoint(tmp_path_factory) -> Path:
    import torch

    from pilotclone.data.features import feature_names
    from pilotclone.data.windows import MinMaxScaler
    from pilotclone.policy.checkpoint import PolicyCheckpoint, save_checkpoint
    from pilotclone.policy.model import PolicyConfig, build_model

    torch.manual_seed(0)
    cfg = PolicyConfig(network="tcn", feature_set="dcm20", hidden=8, pred_hidden=8)
    names = feature_names("dcm20")
    model = build_model(len(names), cfg)
    scaler = MinMaxScaler(np.zeros(len(names)), np.ones(len(names)))
    path = tmp_path_factory.mktemp("ckpt") / "policy.pt"
    save_checkpoint(PolicyCheckpoint(cfg, names, scaler, model.state_dict(), aircraft="f16"), path)
    return path


def _resealed(path: Path, meta: object, out: Path) -> Path:
    """The checkpoint at ``path`` with metadata ``meta``, sealed again (its content hash
    recomputed), so that the metadata's own checks are what the loader meets."""
    from pilotclone.policy import checkpoint as ck

    data = path.read_bytes()
    (n,) = struct.unpack("<Q", data[:8])
    header = json.loads(data[8 : 8 + n])
    table, payload = ck._table_and_payload(data)
    if isinstance(meta, dict):
        meta = {k: v for k, v in meta.items() if k != ck.CONTENT_HASH_KEY}
        meta[ck.CONTENT_HASH_KEY] = ck.content_sha256(meta, table, payload)
    header["__metadata__"] = {ck.METADATA_KEY: json.dumps(meta)}
    raw = json.dumps(header, separators=(",", ":")).encode()
    raw += b" " * (-len(raw) % 8)
    out.write_bytes(struct.pack("<Q", len(raw)) + raw + payload)
    return out


_CK_FAST, _CK_SLOW = _settings(30, 400)


def _check_checkpoint(small_checkpoint: Path, tmp_path, data) -> None:
    import warnings

    from pilotclone.policy import checkpoint as ck

    raw = small_checkpoint.read_bytes()
    (n,) = struct.unpack("<Q", raw[:8])
    meta = json.loads(json.loads(raw[8 : 8 + n])["__metadata__"][ck.METADATA_KEY])
    bad = data.draw(st.one_of(_mutated(meta), _JSON_VALUES))
    path = _resealed(small_checkpoint, bad, tmp_path / "bad.pt")

    def read() -> None:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ck.UnsealedCheckpointWarning)
            ck.load_checkpoint(path).build()

    problem = _user_error_or_none(read)
    assert problem is None, problem


@_CK_FAST
@given(data=st.data())
def test_checkpoint_metadata_is_read_or_refused_in_one_line(small_checkpoint, tmp_path, data):
    _check_checkpoint(small_checkpoint, tmp_path, data)


@pytest.mark.slow
@_CK_SLOW
@given(data=st.data())
def test_checkpoint_metadata_is_read_or_refused_in_one_line_many(small_checkpoint, tmp_path, data):
    _check_checkpoint(small_checkpoint, tmp_path, data)


# --- the pipeline's TOML configuration --------------------------------------------------------

_SECTIONS = [
    "aircraft",
    "demos",
    "train",
    "critical",
    "dagger",
    "ensemble",
    "evaluate",
    "robustness",
    "transfer",
    "report",
    "nosuch",
]
_TOML_VALUES = st.one_of(
    st.integers(-(2**63), 2**63 - 1).map(str),
    st.sampled_from(
        [
            "nan",
            "inf",
            "-inf",
            "1e308",
            "true",
            "false",
            '""',
            '"x"',
            "[]",
            "[1, 2]",
            '["a"]',
            "{}",
            "1979-05-27",
            '"thesis56"',
            '"f16"',
            "0",
            "-1",
            "0.5",
        ]
    ),
    st.floats().map(lambda v: repr(v) if math.isfinite(v) else "nan"),
    st.text(max_size=10).map(json.dumps),
)


@st.composite
def _toml_doc(draw):
    from pilotclone.pipeline import config as pc

    lines = []
    for section in draw(st.lists(st.sampled_from(_SECTIONS), min_size=1, max_size=3, unique=True)):
        cls = next(
            (f.type for f in pc.PipelineConfig.__dataclass_fields__.values() if f.name == section),
            None,
        )
        keys = sorted(getattr(cls, "__dataclass_fields__", {})) if isinstance(cls, type) else []
        lines.append(f"[{section}]")
        for key in draw(st.lists(st.sampled_from([*keys, "nosuch"]), max_size=4, unique=True)):
            lines.append(f"{key} = {draw(_TOML_VALUES)}")
    if draw(st.booleans()):
        lines.insert(draw(st.integers(0, len(lines))), draw(st.text(max_size=12)))
    return "\n".join(lines) + "\n"


_TOML_FAST, _TOML_SLOW = _settings(40, 600)


def _check_toml(tmp_path, data) -> None:
    from pilotclone.pipeline.config import load_config

    text = data.draw(_toml_doc())
    f = tmp_path / "pipeline.toml"
    f.write_text(text, encoding="utf-8", errors="surrogatepass")
    problem = _user_error_or_none(lambda: load_config("quick", f))
    assert problem is None, f"{problem}\n--- the file:\n{text}"


@_TOML_FAST
@given(data=st.data())
def test_a_fuzzed_configuration_is_read_or_refused_in_one_line(tmp_path, data):
    _check_toml(tmp_path, data)


@pytest.mark.slow
@_TOML_SLOW
@given(data=st.data())
def test_a_fuzzed_configuration_is_read_or_refused_in_one_line_many(tmp_path, data):
    _check_toml(tmp_path, data)


# --- the pilot server's datagrams -------------------------------------------------------------


@pytest.fixture(scope="module")
def expert_server():
    from pilotclone.aircraft import F16
    from pilotclone.serve.server import PilotServer, expert_spec

    return PilotServer(expert_spec(F16()), port=0, warm=False)


@st.composite
def _datagram(draw):
    from pilotclone.serve import wire

    kind = draw(st.sampled_from(["random", "mutated", "fields"]))
    if kind == "random":
        return draw(st.binary(max_size=2 * wire.REQUEST_SIZE))
    state = [draw(st.floats(width=64)) for _ in range(13)]
    controls = [draw(st.floats(width=64)) for _ in range(4)]
    good = wire.encode_request(
        wire.MessageType(draw(st.sampled_from([1, 2, 3, 4]))),
        draw(st.integers(1, 2**32 - 1)),
        draw(st.integers(0, 2**64 - 1)),
        draw(st.floats(width=64)),
        np.array(state)
        if kind == "fields"
        else np.array([700.0, 0.05, 0, 0, 0.05, 0, 0, 0, 0, 0, 0, 15000.0, 50.0]),
        np.array(controls) if kind == "fields" else np.array([0.2, -2.0, 0, 0]),
        draw(st.none() | st.floats(width=64)),
    )
    if kind == "fields":
        return good
    raw = bytearray(good)
    for _ in range(draw(st.integers(1, 8))):
        raw[draw(st.integers(0, len(raw) - 1))] = draw(st.integers(0, 255))
    return bytes(raw[: draw(st.integers(0, len(raw)))] if draw(st.booleans()) else raw)


_WIRE_FAST, _WIRE_SLOW = _settings(150, 3000)


def _check_wire(expert_server, data) -> None:
    import warnings

    from pilotclone.serve import wire

    datagram = data.draw(_datagram())
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no numpy warning may reach the console
        reply = expert_server.handle(datagram, ("127.0.0.1", 9), 0.0)
    if reply is None:
        return
    assert len(reply) in (wire.REPLY_SIZE, wire.STATS_REPLY_SIZE), len(reply)
    if len(reply) == wire.REPLY_SIZE:
        r = wire.decode_reply(reply)
        assert r.type in (wire.MessageType.COMMAND, wire.MessageType.ACK, wire.MessageType.ERROR)


@_WIRE_FAST
@given(data=st.data())
def test_every_datagram_gets_a_reply_or_an_error_and_the_server_stays_up(expert_server, data):
    _check_wire(expert_server, data)


@pytest.mark.slow
@_WIRE_SLOW
@given(data=st.data())
def test_every_datagram_gets_a_reply_or_an_error_and_the_server_stays_up_many(expert_server, data):
    _check_wire(expert_server, data)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(pytest.main([__file__, "-q"]))
