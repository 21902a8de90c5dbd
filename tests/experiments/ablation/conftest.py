"""Fixtures of the ablation tests: the fake ``sphpose`` (in-process) and a fake config backend."""

from __future__ import annotations

import functools
import hashlib
import importlib.util
import json
import sys
import threading
from pathlib import Path

import pytest

FAKE_PATH = Path(__file__).with_name("fake_sphpose.py")
_spec = importlib.util.spec_from_file_location("fake_sphpose", FAKE_PATH)
fake = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(fake)

@functools.lru_cache(maxsize=None)
def config_defaults(profile: str) -> dict[str, str]:
    """{dotted key: ``--set`` text} of every key the suites switch or set, read from the real config
    of ``profile`` (an override equal to one of these does not change the hash)."""
    from sphpose_cli.config import config_to_dict, load_config
    from sphpose_cli.experiments.ablation.suites import ABLATION_SETTINGS, KEYS, format_value

    tree = config_to_dict(load_config(profile, None, []))
    out = {}
    settings = [o.split("=", 1)[0] for sets in ABLATION_SETTINGS.values() for o in sets]
    for dotted in (*KEYS.values(), *settings):
        node = tree
        for part in dotted.split("."):
            node = node[part]
        out[dotted] = format_value(node)
    return out


class FakeBackend:
    """Config hash = SHA of the profile and the overrides that differ from the real config's
    defaults (what a resolved config hash does), without resolving a whole config per variant."""

    def __init__(self, epochs: int = 10):
        self.epochs = epochs
        self.calls = 0

    def config_hash(self, profile, overrides):
        self.calls += 1
        defaults = config_defaults(profile)
        kv = dict(o.split("=", 1) for o in overrides)
        unknown = set(kv) - set(defaults)
        assert not unknown, unknown
        eff = {k: v for k, v in kv.items() if defaults[k] != v}
        return hashlib.sha256(json.dumps([profile, sorted(eff.items())]).encode()).hexdigest()[:12]

    def default_epochs(self, profile):
        return self.epochs


#: the in-process fake swaps os.environ, which the runner's job threads share: one call at a time, or a
#: thread restoring the environment hides FAKE_CALLS from another's call (a lost record, seen under load)
_FAKE_LOCK = threading.Lock()


def in_process_runner(argv, log, env):
    """A CommandRunner calling the fake in-process; ``argv[0]`` is the fake's 'program'."""
    log.parent.mkdir(parents=True, exist_ok=True)
    import os

    with _FAKE_LOCK:
        old = dict(os.environ)
        os.environ.update({k: v for k, v in env.items() if k.startswith("FAKE_")})
        try:
            return fake.main([str(a) for a in argv[1:]])
        finally:
            os.environ.clear()
            os.environ.update(old)


def in_process_probe(sphpose, words):
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        fake.main([*words, "--help"])
    return buf.getvalue()


def calls(path: Path, cmd: str | None = None) -> list[dict]:
    if not path.exists():
        return []
    rows = [json.loads(x) for x in path.read_text().splitlines()]
    return [r for r in rows if cmd is None or r["cmd"] == cmd]


@pytest.fixture
def fake_env(tmp_path, monkeypatch):
    """Work in tmp_path with FAKE_CALLS recording every call; yields the calls file."""
    monkeypatch.chdir(tmp_path)
    path = tmp_path / "calls.jsonl"
    monkeypatch.setenv("FAKE_CALLS", str(path))
    monkeypatch.delenv("FAKE_FAIL", raising=False)
    monkeypatch.delenv("FAKE_KILL_ONCE", raising=False)
    monkeypatch.setenv("FAKE_INFER_SET", "1")
    return path


FAKE_PREFIX = ["fake-sphpose"]
SCRIPT_PREFIX = [sys.executable, str(FAKE_PATH)]


class Kit:
    """Everything a test needs to drive the ablation runner with the fake ``sphpose``."""

    FakeBackend = FakeBackend
    runner = staticmethod(in_process_runner)
    probe = staticmethod(in_process_probe)
    calls = staticmethod(calls)
    fake = fake
    prefix = FAKE_PREFIX
    script = SCRIPT_PREFIX


@pytest.fixture
def kit() -> type[Kit]:
    return Kit
