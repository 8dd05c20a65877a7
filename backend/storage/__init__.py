"""Blob storage over opaque, content-addressed keys (local filesystem now, S3 later)."""

from backend.storage.base import InvalidKey, ObjectTooLarge, Storage
from backend.storage.local import LocalStorage

__all__ = ["InvalidKey", "LocalStorage", "ObjectTooLarge", "Storage"]
