"""The gimbal as a MAVLink Gimbal Protocol v2 *gimbal device* (PX4, ArduPilot, MAVSDK).

Layers, pure first:

- :mod:`.enums` — the common.xml numbers (flags, ids, results) without pymavlink;
- :mod:`.frames` — MAVLink's FRD/NED ``(w, x, y, z)`` ↔ quatgimbal's FLU/z-up ``(x, y, z, w)``;
- :mod:`.info` — a config → GIMBAL_DEVICE_INFORMATION (limits in rad, NaN for absent axes, cap_flags);
- :mod:`.target` — GIMBAL_DEVICE_SET_ATTITUDE → a :class:`~.target.Target`, addressing;
- :mod:`.health` — failure_flags from joint limits, servo errors, comms, the manager;
- :mod:`.session` — the protocol state machine and the status message;
- :mod:`.link` — the pymavlink connection (imported lazily; extra ``quatgimbal[mavlink]``).
"""
