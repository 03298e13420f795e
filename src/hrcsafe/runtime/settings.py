"""Settings of the safety runtime's human-state estimator (the ``[tracking]`` table of a
scenario, less what only the simulated cameras use)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from hrcsafe.config import Settings, instance, number
from hrcsafe.errors import ConfigError
from hrcsafe.settings import preset
from hrcsafe.tracking.qekf import PAPER_EKF_Q
from hrcsafe.tracking.settings import FusionSettings, GateSettings, ProcessSettings


@dataclass(frozen=True)
class EstimatorSettings(Settings):
    """What turns skeleton frames into the human state the safety filter sees.

    Attributes
    ----------
    bones_epsilon_m : float
        Skeleton Bones threshold :math:`\\epsilon` [m].
    hidden_part_margin_m : float
        Added [m] to the bound of every hidden body part (the hidden-body-part rule:
        uncertainty of the reference bone lengths and of the tracked joint it is bounded from).
    mirror_bone_tolerance : float
        How much longer [-] than its mirror bone (``Skeleton.mirror``) a bone never measured at
        set-up is taken to be by the hidden-body-part rule (0.1: 10 %; never beyond the bone's
        adult maximum ``max_bone_m``).  A person's left and right bones differ by a few per cent
        (leg-length differences of more than 2 cm are rare).
    exit_radius_m : float
        Radius [m] of the monitored zone around the robot base frame's z axis, for people who
        leave (0: nobody is ever forgotten; :mod:`hrcsafe.runtime.estimator`).  A person whose
        track times out is forgotten when their last estimate lay wholly outside it and every
        camera still sends frames (a frame without a valid joint when it sees nobody); an empty
        zone is then a valid state with nobody in it.  It relies on the cameras seeing the
        whole zone; at least the arm's reach plus :data:`~hrcsafe.runtime.estimator.
        EXIT_MARGIN_M`.
    fusion : FusionSettings
        Timeout (no frame for this long: the human state is invalid and the robot brakes),
        re-ordering bounds (``[tracking.fusion]``).
    gates : GateSettings
        Outlier gates and re-initialisation (``[tracking.gates]``).
    process : ProcessSettings
        Process models of the filters (``[tracking.process.lkf]``, ``[tracking.process.ekf]``).
    """

    section = "tracking"

    bones_epsilon_m: float = number(0.03, lo=0.0, hi=0.5, unit="m")
    hidden_part_margin_m: float = number(0.05, lo=0.0, hi=1.0, unit="m")
    mirror_bone_tolerance: float = number(0.1, lo=0.0, hi=1.0)
    exit_radius_m: float = number(0.0, lo=0.0, hi=100.0, unit="m (0: never forget)")
    fusion: FusionSettings = instance(FusionSettings, factory=FusionSettings)
    gates: GateSettings = instance(GateSettings, factory=GateSettings)
    process: ProcessSettings = instance(ProcessSettings, factory=ProcessSettings)

    def check(self) -> None:
        # a joint whose measurements a gate keeps rejecting must be re-initialised before it
        # times out and stops the robot
        if not self.gates.reinit_after_s < self.fusion.timeout_s:
            raise ConfigError(
                "tracking.gates.reinit_after_s",
                self.gates.reinit_after_s,
                f"a time < tracking.fusion.timeout_s = {self.fusion.timeout_s} s",
            )


#: The ``[tracking]`` keys of each preset that differ from the settings' defaults: the
#: ``paper`` preset's orientation filters run with the paper's Q (Section 7.1.1); the
#: ``default`` preset's with the measured :data:`~hrcsafe.tracking.qekf.DEFAULT_EKF_Q`.
PRESET_TRACKING: dict[str, dict[str, Any]] = {
    "default": {},
    "paper": {"process": {"ekf": {"q_step": list(PAPER_EKF_Q)}}},
}


def _merged(base: dict[str, Any], over: Any) -> Any:
    """``over`` laid over ``base``, tables merged key by key (``over`` wins)."""
    if not isinstance(over, dict):
        return over
    out = dict(base)
    for k, v in over.items():
        out[k] = _merged(base[k], v) if isinstance(base.get(k), dict) else v
    return out


def tracking_table(preset_name: str, table: Any) -> Any:
    """A scenario's ``[tracking]`` table over the keys preset ``preset_name`` sets
    (:data:`PRESET_TRACKING`; the scenario's own keys win)."""
    preset(preset_name)  # an unknown name is an error
    return _merged(PRESET_TRACKING[preset_name], table)
