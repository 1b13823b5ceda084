"""The bridge to a real Pioneer (PSOS/P2OS/ARCOS) with a SICK PLS or LMS2xx laser."""

from .backend import LASER_MODELS, PioneerBackend
from .link import LaserLink, LinkFault, PioneerLink, open_port

__all__ = ["LASER_MODELS", "LaserLink", "LinkFault", "PioneerBackend", "PioneerLink", "open_port"]
