"""Shared learning infrastructure: diffusion, network components, training samples and the trainer.

CosmoH2G and the learned baselines build on these one-job modules instead of carrying their own
copies (DESIGN §5): :mod:`.diffusion` (schedules and samplers), :mod:`.point_transformer`
(point-cloud encoder), :mod:`.dit` (adaLN-Zero token denoiser), :mod:`.representations` (action
codes ⇄ SE(3)), :mod:`.samples` (episode → normalised training arrays) and :mod:`.trainer`
(progress bar, checkpoints, resume, log, loss curve).
"""
