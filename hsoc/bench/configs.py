"""The four configurations of the paper's Tables I-IV: a ranger and a robot model each.

"ideal" is the paper's RS (exact sensors, no dynamics), "realistic" its SS (Saphira's noisy
Pioneer 1); the laser has 361 beams, the sonar is the Pioneer 1's seven.
"""

from __future__ import annotations

#: The four configurations: (ranger, model).
CONFIGS: tuple[tuple[str, str], ...] = (
    ("laser", "ideal"),
    ("laser", "realistic"),
    ("sonar", "ideal"),
    ("sonar", "realistic"),
)

#: The configurations as the paper names them: (ranger, model) -> label.
CONFIG_LABELS: dict[tuple[str, str], str] = {
    ("laser", "ideal"): "RS/laser",
    ("laser", "realistic"): "SS/laser",
    ("sonar", "ideal"): "RS/sonar",
    ("sonar", "realistic"): "SS/sonar",
}


def config_label(ranger: str, model: str) -> str:
    """The paper's name of a configuration (``RS/laser``), else ``MODEL/RANGER``."""
    return CONFIG_LABELS.get((ranger, model), f"{model}/{ranger}")
