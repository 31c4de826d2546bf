"""Opening onnxruntime sessions from a model folder, with clear errors.

A missing file raises ``FileNotFoundError`` naming the folder and every file
expected; a requested execution provider that did not load (onnxruntime falls
back to the CPU silently, about ten times slower) is reported with a warning.
"""

from __future__ import annotations

import logging
import os
import warnings
from pathlib import Path

import onnxruntime as ort

log = logging.getLogger(__name__)


class ProviderFallbackWarning(RuntimeWarning):
    """An execution provider that was asked for is not active in a session."""


def check_model_files(model_dir: str | Path, files: list[str], what: str) -> list[Path]:
    """Paths of ``files`` in ``model_dir``; raise naming the folder and the files expected."""
    folder = Path(model_dir)
    paths = [folder / f for f in files]
    missing = [p.name for p in paths if not p.is_file()]
    if missing:
        raise FileNotFoundError(
            f"{what}: model folder {str(folder)!r} lacks {', '.join(missing)} "
            f"(expected files: {', '.join(files)})")
    return paths


def open_session(path: Path, providers: list[str], threads: int | None = None
                 ) -> ort.InferenceSession:
    """An ``InferenceSession`` on ``providers``; warns when one of them fell back."""
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads or os.cpu_count() or 1
    opts.log_severity_level = 3
    available = ort.get_available_providers()
    unknown = [p for p in providers if p not in available]
    if unknown:
        warnings.warn(f"{path.name}: execution provider(s) {', '.join(unknown)} not available "
                      f"in this onnxruntime (available: {', '.join(available)}); using the rest",
                      ProviderFallbackWarning, stacklevel=2)
    use = [p for p in providers if p in available] or ["CPUExecutionProvider"]
    session = ort.InferenceSession(str(path), sess_options=opts, providers=use)
    active = session.get_providers()
    for p in use:
        if p not in active:
            warnings.warn(f"{path.name}: {p} did not load, running on {', '.join(active)}",
                          ProviderFallbackWarning, stacklevel=2)
    log.debug("%s on %s", path.name, active)
    return session


def input_names(session: ort.InferenceSession) -> list[str]:
    return [i.name for i in session.get_inputs()]


def output_names(session: ort.InferenceSession) -> list[str]:
    return [o.name for o in session.get_outputs()]
