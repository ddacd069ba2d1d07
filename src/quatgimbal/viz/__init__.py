"""Seeing a run: Rerun recordings (:mod:`.rerun_log`, the ``viz`` extra's ``rerun-sdk``) and
MuJoCo's live passive viewer (:mod:`.viewer`).

Nothing here parses arguments or prints; ``rerun`` and ``mujoco`` are imported only when a
recording or a viewer is opened.
"""
