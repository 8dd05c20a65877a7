"""The HTTP layer: the only code that imports fastapi/starlette."""
