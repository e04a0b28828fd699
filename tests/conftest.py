"""Fixtures shared by the test modules."""
from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def fast_protocol(tmp_path_factory) -> Path:
    """The paper's protocol flushing (and so checkpointing) every simulated second."""
    text = (ROOT / "models/protocols/paper.toml").read_text()
    assert "flush_every_s = 20.0" in text
    path = tmp_path_factory.mktemp("protocol") / "fast.toml"
    text = text.replace("flush_every_s = 20.0", "flush_every_s = 1.0")
    assert "checkpoint_every_wall_s = 2.0" in text
    path.write_text(text.replace("checkpoint_every_wall_s = 2.0", "checkpoint_every_wall_s = 0.0"))
    return path
