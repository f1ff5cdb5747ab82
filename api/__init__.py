"""The interfaces of MODUR: the ``modur`` command line and the HTTP service."""
