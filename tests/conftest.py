"""Test configuration: hypothesis runs derandomised in CI so that a run is reproducible;
the report tools under ``scripts/`` (not part of the package) are importable; the
persistent calibration cache (pldem.cache) is a fresh folder per session, so every
test measures what this session's code computes."""

import os
import sys
import tempfile
from pathlib import Path

from hypothesis import settings

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "scripts"))

os.environ["PLDEM_CACHE_DIR"] = tempfile.mkdtemp(prefix="pldem-cache-")

settings.register_profile("ci", derandomize=True, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")
