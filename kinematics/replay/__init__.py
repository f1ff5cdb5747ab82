"""The plan replay simulator and the frames of its previews (docs/replay.md).

:func:`replay` steps a plan through time and checks it against the model without any
code of ``planner/``; ``simulator`` runs a plan, ``checks`` and ``events`` are what it
checks on every sample and at every connector change, ``goal`` the final state,
``measures`` by how much a module constraint fails, ``report`` the report and its
tolerances, ``preview_frames`` the frames a preview shows.
"""

from kinematics.replay.simulator import DEFAULT_MAX_STEP_RAD, load_configuration, replay

__all__ = ["DEFAULT_MAX_STEP_RAD", "load_configuration", "replay"]
