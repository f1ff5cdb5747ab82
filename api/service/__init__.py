"""The planner service: HTTP API, planning jobs, executions and durable state.

``create_app(settings)`` builds the FastAPI application; ``modur serve`` runs it.
"""

from api.service.app import create_app
from api.service.settings import ServiceSettings

__all__ = ["ServiceSettings", "create_app"]
