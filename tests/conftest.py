"""Shared fixtures: the ETH/UCY directory (skip when absent) and headless rendering."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

REPO = Path(__file__).resolve().parents[1]
DEFAULT_DATA = REPO.parent / "shared" / "datasets" / "eth_ucy"


@pytest.fixture(scope="session")
def data_dir() -> Path:
    """ETH/UCY in the Social-GAN format, from $ECAS_MJ_DATA or ../shared/datasets/eth_ucy."""
    path = Path(os.environ.get("ECAS_MJ_DATA") or DEFAULT_DATA)
    if not (path / "all_data").is_dir():
        pytest.skip(f"ETH/UCY data not found at {path}: set ECAS_MJ_DATA to the data directory")
    return path
