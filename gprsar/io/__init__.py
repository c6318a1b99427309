"""Dataset I/O: the in-memory form (`ScanRecords`), the flag bits and the HDF5 dataset reader/writer."""

from gprsar.io.dataset import (
    FORMAT_NAME,
    FORMAT_VERSION,
    DatasetFormatError,
    DatasetOpenError,
    DatasetReader,
    DatasetWriter,
    IncompleteDatasetWarning,
    ScanPositions,
    iter_chunks,
    read_dataset,
    read_scan_positions,
    scene_from_dict,
    scene_from_json,
    scene_to_json,
    targets_from_table,
    targets_to_table,
    write_dataset,
)
from gprsar.io.records import ScanRecords

__all__ = [
    "FORMAT_NAME", "FORMAT_VERSION", "DatasetFormatError", "DatasetOpenError", "DatasetReader", "DatasetWriter",
    "IncompleteDatasetWarning", "ScanPositions", "ScanRecords", "iter_chunks", "read_dataset", "read_scan_positions",
    "scene_from_dict", "scene_from_json", "scene_to_json", "targets_from_table", "targets_to_table", "write_dataset",
]
