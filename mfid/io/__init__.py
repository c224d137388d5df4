"""Dataset files: the :class:`Dataset` type, reading/writing CSV and Parquet, schema checks.

The contract's checks live in :mod:`mfid.io.schema`, the files in :mod:`mfid.io.formats`, unit
suspicions in :mod:`mfid.io.units_check`; ``datasets/README.md`` is for users.  The names below are
imported on first use (:mod:`mfid._lazy`): ``mfid.io.files`` alone does not load pandas.
"""

from mfid._lazy import lazy_attributes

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

__getattr__, __dir__ = lazy_attributes(__name__, {
    "dataset": ("BLOCKS", "REQUIRED_BLOCKS", "SEGMENT_COLUMN", "SUFFIXES", "Dataset", "read_dataset", "sidecar_path",
                "validate_frame"),
    "external": ("import_table",),
    "importers": ("import_log",),
    "summary": ("summarize",),
})
