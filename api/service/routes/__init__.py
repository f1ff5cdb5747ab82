"""The HTTP routes, thin: parse, call the service's parts, shape the answer."""
