"""CVAE augmentation (Maeda & Ukita; MotionAug CVPR 2022): an LSTM conditional VAE with a
sequence and a frame discriminator, trained on fixed-length windows (see docs/cvae.md).

Modules: :mod:`.representation` (features, windows, normalisation; numpy only),
:mod:`.model` (torch networks and loss terms), :mod:`.train` (presets, loop, checkpoints),
:mod:`.sample` (loading a model, generating Motions).
"""
