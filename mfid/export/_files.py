"""Writing export files: all targets of one export staged together, checked before anything is written."""

from __future__ import annotations

from pathlib import Path

from mfid.errors import ModelError
from mfid.io.files import staged_write
from mfid.io.formats import SUFFIXES
from mfid.models import Model
from mfid.models.base import is_model_file

__all__ = ["write_texts", "format_float"]


def format_float(x: float) -> str:
    """Shortest text that reads back to the same double as x (``repr``)."""
    return repr(float(x))


def _protected(model: Model) -> set[Path]:
    """Files an export must never overwrite: the URDF the model's robot was read from."""
    robot = getattr(model, "robot", None)
    source = getattr(robot, "source", None)
    return set() if source is None else {Path(source).resolve()}


def write_texts(model: Model, *files: tuple[str | Path, str]) -> list[Path]:
    """Write ``(path, text)`` pairs with :func:`mfid.io.files.staged_write`, renamed in the order given.

    model : the model exported (its robot's source URDF is protected).  files : ``(path, text)`` pairs.
    Every target is checked first (not a directory, folder exists, not the model's own source URDF, not an
    existing mfid model file or dataset file), so a refused export leaves nothing behind; on any failure while writing, no target is changed.
    Returns the target paths.  Raises ModelError naming the path and what to do.
    """
    targets = [Path(p) for p, _ in files]
    protected = _protected(model)
    for t in targets:
        if t.is_dir():
            raise ModelError(f"cannot write {t}: it is a directory; give a file name, e.g. {t / 'model_identified'}")
        if not t.parent.is_dir():
            raise ModelError(f"cannot write {t}: folder {t.parent} does not exist")
        if t.resolve() in protected:
            raise ModelError(f"cannot write {t}: it is the URDF this model's robot was read from; "
                             "choose another output file")
        if t.exists() and (is_model_file(t) or t.name.lower().endswith(SUFFIXES)):
            what = "an mfid model file" if is_model_file(t) else "a dataset file"
            raise ModelError(f"refusing to overwrite {t}: it is {what} (an export never replaces a model or a log); "
                             "choose another output file")
    try:
        with staged_write(*targets) as tmps:
            for tmp, (_, text) in zip(tmps, files):
                tmp.write_text(text)
    except OSError as exc:
        raise ModelError(f"cannot write {exc.filename or targets[0]}: {exc.strerror or exc}") from exc
    return targets
