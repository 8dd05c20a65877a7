"""Blob storage over opaque, content-addressed keys (local filesystem now, S3 later)."""

from backend.storage.base import (
    CorruptObject,
    InvalidKey,
    ObjectTooLarge,
    Storage,
    StorageUnavailable,
)
from backend.storage.local import LocalStorage

__all__ = ["CorruptObject", "InvalidKey", "LocalStorage", "ObjectTooLarge", "Storage",
           "StorageUnavailable"]
