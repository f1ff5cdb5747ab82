"""The operator page (static files the service serves)."""
