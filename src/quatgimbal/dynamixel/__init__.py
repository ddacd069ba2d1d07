"""The host side of Dynamixel Protocol 2.0: what runs on the computer that drives the servos.

* :mod:`.protocol` — packets, CRC and byte stuffing (shared with the emulator);
* :mod:`.control_table` — the one home of register addresses, model names and tables;
* :mod:`.bus` — :class:`~.bus.Bus`, transactions on the real ``dynamixel_sdk`` with retries;
* :mod:`.backend` — :class:`~.backend.DynamixelGimbal`, the ``Gimbal`` interface on servos;
* :mod:`.tools` — scan, reboot and calibration reads.

The servo side (the emulator) is :mod:`quatgimbal.emulator`; nothing here imports it.
Importing this package imports neither ``dynamixel_sdk`` nor any pty code.
"""

from .control_table import KNOWN_MODELS, MODEL_NAMES, MODEL_NUMBERS, ModelSpec, model_name, model_spec

__all__ = ["KNOWN_MODELS", "MODEL_NAMES", "MODEL_NUMBERS", "ModelSpec", "model_name", "model_spec"]
