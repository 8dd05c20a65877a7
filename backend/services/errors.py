"""Domain errors. The API maps each to its HTTP status and the error envelope
``{"error": {"code", "message", "details"}}``; workers turn them into job failures."""

from __future__ import annotations

from typing import Any


class ServiceError(Exception):
    """Base class: ``code`` is a stable machine-readable name, the message is for people."""

    code = "error"
    status = 400

    def __init__(self, message: str, *, code: str | None = None,
                 details: dict[str, Any] | None = None) -> None:
        super().__init__(message)
        self.message = message
        if code is not None:
            self.code = code
        self.details = details or {}


class NotFound(ServiceError):
    code = "not_found"
    status = 404


class InvalidInput(ServiceError):
    code = "invalid"
    status = 422


class Conflict(ServiceError):
    code = "conflict"
    status = 409


class LimitExceeded(ServiceError):
    code = "limit_exceeded"
    status = 413


class TooManyJobs(ServiceError):
    code = "too_many_jobs"
    status = 429


class Unavailable(ServiceError):
    code = "unavailable"
    status = 503


class NotAuthenticated(ServiceError):
    code = "not_authenticated"
    status = 401


class Forbidden(ServiceError):
    code = "forbidden"
    status = 403


class TooManyAttempts(ServiceError):
    code = "too_many_attempts"
    status = 429

    def __init__(self, message: str, *, retry_after: int, **kwargs) -> None:
        super().__init__(message, **kwargs)
        self.retry_after = retry_after


class QuotaExceeded(ServiceError):
    code = "quota_exceeded"
    status = 413
