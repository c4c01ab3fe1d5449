"""Import MuJoCo whatever ``MUJOCO_GL`` says: only ``heli-mj render`` needs OpenGL.

``import mujoco`` raises ``RuntimeError`` when ``MUJOCO_GL`` names a backend
it does not know (``MUJOCO_GL=nonexistent``), and an error from PyOpenGL when
the backend's library is missing (``MUJOCO_GL=osmesa`` without libOSMesa),
which would break every command.
This module is imported first by :mod:`heli_mj`: on that error it imports
MuJoCo with its rendering disabled and puts the user's value back, so
simulation works and :mod:`heli_mj.render` (which renders in a child process
with ``MUJOCO_GL=egl`` unless the value is a headless backend) still sees it.
"""

from __future__ import annotations

import os
import sys

GL_ENV = "MUJOCO_GL"


def import_mujoco():
    """``import mujoco``; on an invalid ``MUJOCO_GL``, with rendering disabled for the import only."""
    try:
        import mujoco
    except (RuntimeError, ImportError, AttributeError, OSError) as exc:
        # an unknown backend is a RuntimeError naming MUJOCO_GL; a known one whose library is
        # missing (osmesa without libOSMesa) fails inside PyOpenGL with one of the others
        if GL_ENV not in os.environ or (isinstance(exc, RuntimeError) and GL_ENV not in str(exc)):
            raise
        for name in [m for m in sys.modules if m == "mujoco" or m.startswith("mujoco.")]:
            del sys.modules[name]  # a half-imported package: start again
        saved = os.environ[GL_ENV]
        os.environ[GL_ENV] = "disable"
        try:
            import mujoco
        finally:
            os.environ[GL_ENV] = saved
    return mujoco


import_mujoco()
