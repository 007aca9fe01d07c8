"""Motion-prediction benchmark (MotionAug's protocol on HDM05): does augmentation help prediction?

* :mod:`.data` -- downsampling, joints, 12 + 30 frame windows in the last observed frame's
  root/heading frame, leave-one-actor-out, augmented folders and the leakage check.
* :mod:`.models` -- residual seq2seq GRU (Martinez 2017), siMLPe-style MLP (Guo 2023), zero velocity.
* :mod:`.train` -- seeded training with early stopping, MPJPE per horizon.
* :mod:`.benchmark` -- sets x predictors x seeds x folds, cached runs (``run_benchmark``).
* :mod:`.report` -- table (md/csv/json) and plot; ``report_section(out)`` for an HTML report.
"""
from physaug.evaluate.prediction.data import FPS, N_OBS, N_PRED, SIX_CLASSES, WINDOW, LeakageError

__all__ = ["FPS", "N_OBS", "N_PRED", "WINDOW", "SIX_CLASSES", "LeakageError"]
