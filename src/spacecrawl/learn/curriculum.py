"""Target-distance curriculum (paper §5.1.2).

Episodes start with the body target range at `start` (0: hold the initial pose while the arms
step to targets within the EE range). Whenever the mean body error of the last
`min_episodes` completed full-length episodes is under `error_threshold`, the body range grows by
`step`, up to the target generator's ceiling. The EE range is fixed (the paper's 0.2 m).
"""

from __future__ import annotations

import numpy as np

from spacecrawl.learn.config import CurriculumConfig


class BodyRangeCurriculum:
    def __init__(self, cfg: CurriculumConfig, max_range: float):
        self.cfg, self.max_range = cfg, max_range
        self.body_range = min(cfg.start, max_range)
        self._errors: list[float] = []

    def observe(self, episode_body_errors: np.ndarray) -> bool:
        """Record finished episodes' mean body errors (m); returns True when the range grew."""
        self._errors.extend(float(e) for e in np.ravel(episode_body_errors))
        if len(self._errors) < self.cfg.min_episodes:
            return False
        mean = float(np.mean(self._errors))
        self._errors.clear()
        if mean < self.cfg.error_threshold and self.body_range < self.max_range:
            self.body_range = min(self.body_range + self.cfg.step, self.max_range)
            return True
        return False

    def state_dict(self) -> dict:
        return {"body_range": self.body_range, "errors": list(self._errors)}

    def load_state_dict(self, d: dict) -> None:
        self.body_range = float(d["body_range"])
        self._errors = list(d.get("errors", []))
