"""Celery tasks: thin wrappers that take IDs, re-fetch, and call the job modules."""
