"""Where the repository's data lives (models/, built FMUs, configuration files)."""
from __future__ import annotations

import os
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent
MODELS_DIR = Path(os.environ.get("COSIM_MODELS_DIR", REPO_ROOT / "models"))
