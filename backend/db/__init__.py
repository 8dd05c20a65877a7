"""Database layer: SQLAlchemy 2.0 models, engine/session factories, Alembic migrations.

Importing this package creates no engine and opens no connection; the app's
lifespan and the worker's start-up call :func:`backend.db.session.create_engine_for`.
"""
