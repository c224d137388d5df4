"""Dataset files: the :class:`Dataset` type, reading/writing CSV and Parquet, schema checks.

The contract's checks live in :mod:`mfid.io.schema`, the files in :mod:`mfid.io.formats`, unit
suspicions in :mod:`mfid.io.units_check`; ``datasets/README.md`` is for users.
"""

from mfid.io.dataset import (
    BLOCKS,
    REQUIRED_BLOCKS,
    SEGMENT_COLUMN,
    SUFFIXES,
    Dataset,
    read_dataset,
    sidecar_path,
    validate_frame,
)
from mfid.io.external import import_table
from mfid.io.importers import import_log
from mfid.io.summary import summarize

__all__ = [
    "BLOCKS",
    "REQUIRED_BLOCKS",
    "SEGMENT_COLUMN",
    "SUFFIXES",
    "Dataset",
    "read_dataset",
    "sidecar_path",
    "validate_frame",
    "summarize",
    "import_table",
    "import_log",
]
