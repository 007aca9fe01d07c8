"""Knobs that configs no longer take (tried and not kept), with the value at which each did nothing.

A config, run record or policy file that names one at that value still loads (the knob is dropped); at any
other value it is refused with one error naming it.
"""
from __future__ import annotations

from physaug.errors import ValidationError

ANY = object()  #: a knob that did nothing on its own: any value is its no-op value

#: MPCConfig knobs and their no-op values
REMOVED_MPC = {
    "stance_gain": 0.0, "torso_world": 0.0, "com_kp": 0.0, "com_kd": 0.0, "ankle_kp": 0.0, "ankle_kd": 0.0,
    "gain_scale": 1.0, "ff_lead": 1.0, "ff_lead_scale": {}, "stance_noise": 1.0, "w_foot": 0.0, "w_slip": 0.0,
    "w_lift": 0.0, "lift_tol": ANY, "mppi_temperature": 0.0, "contact_timeconst": None, "cone": "pyramidal",
    "impratio": 1.0, "noslip_iterations": 0, "ankle_support": None, "foot_gain": 1.0, "foot_gain_swing": 1.0,
    "foot_condim": 3, "foot_torsion": None, "foot_roll": None}
#: TrainConfig knobs (some also policy environment settings) and their no-op values
REMOVED_TRAIN = {"push_force": 0.0, "push_rate": ANY, "push_s": ANY, "obs_error": False, "source_speed": [1.0, 1.0],
                 "source_clips": 0.0, "obs_future": [], "obs_phase": True}


def _noop(value, noop) -> bool:
    """Whether ``value`` is the knob's no-op value ``noop``."""
    if noop is ANY:
        return True
    if noop is None:
        return value is None
    if isinstance(noop, list):
        return isinstance(value, (list, tuple)) and [float(v) for v in value] == noop
    if isinstance(noop, bool) or isinstance(value, bool):
        return value is noop or value == noop and type(value) is type(noop)
    try:
        return value == noop
    except Exception:  # noqa: BLE001 - any odd value is not the no-op one
        return False


def drop_removed(d: dict, removed: dict, where: str) -> dict:
    """``d`` without the removed knobs set to their no-op values; one ValidationError naming those set otherwise."""
    bad = sorted(k for k in d if k in removed and not _noop(d[k], removed[k]))
    if bad:
        one = len(bad) == 1
        raise ValidationError(f"{where}: {', '.join(bad)} {'is' if one else 'are'} no longer "
                              f"{'a knob' if one else 'knobs'} (tried and not kept); remove "
                              f"{'it' if one else 'them'} from the config")
    return {k: v for k, v in d.items() if k not in removed}
