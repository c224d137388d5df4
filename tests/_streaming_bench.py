"""validation/streaming_benchmark.py loaded once as a module for the streaming tests (its log writers and
comparisons); validation/ goes on sys.path first, the script imports validation/_common.py."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

BENCH = Path(__file__).resolve().parents[1] / "validation" / "streaming_benchmark.py"
if str(BENCH.parent) not in sys.path:
    sys.path.insert(0, str(BENCH.parent))
_spec = importlib.util.spec_from_file_location("_validation_streaming_benchmark", BENCH)
bench = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bench)
