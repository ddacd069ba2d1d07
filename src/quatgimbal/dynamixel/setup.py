"""``quatgimbal setup``: the guided bring-up of a gimbal's servos, one at a time.

Servos already answering at their joint's ID and the config's baud (with the right model)
are left alone. For each other joint the user is asked to connect that joint's servo
alone; the one new servo (at the factory 57600 baud, or at the config's baud under an ID
no joint has yet) is looked for until a timeout, then given the joint's ID and the
config's baud with :func:`.bringup.set_id` / :func:`.bringup.set_baud` (torque off,
verified by ping). Two servos sharing an ID, a servo of another model than the joint's or
more than one new servo stop it before anything is written to that servo.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

from ..errors import BackendError
from .bringup import FACTORY_BAUD, FACTORY_ID, Change, collision_message, broadcast_ids, bus_at, count_answers, set_baud, \
    set_id
from .control_table import model_name

if TYPE_CHECKING:
    from ..config import GimbalConfig


@dataclass(frozen=True)
class SetupStep:
    """One joint's servo after ``setup``: ``change`` None if it was already set up."""

    joint: str
    id: int
    baud: int
    change: Change | None


def bring_up(cfg: "GimbalConfig", port: str, *, ask: Callable[[str], None], say: Callable[[str], None],
             wait_s: float = 60.0, poll_s: float = 0.2) -> list[SetupStep]:
    """Give every configured servo its ID and the config's baud, one servo at a time.

    Servos already answering at their ID and the config's baud (with the right model) are
    left alone. For each other joint ``ask(message)`` asks the user to connect that joint's
    servo alone (the CLI waits for Enter, or not with ``--yes``); then the one new servo
    (at the factory 57600 baud, or at the config's baud under an ID no joint has yet) is
    looked for until ``wait_s`` has passed, given the joint's ID and baud and verified.
    Returns the joints in config order.
    """
    target = cfg.backend.baud
    steps: list[SetupStep] = []
    pending = []
    with bus_at(port, target) as bus:
        for index, joint in enumerate(cfg.joints):
            answers = count_answers(bus, joint.servo.id)
            if answers.count > 1:
                raise BackendError(collision_message(port, joint.servo.id, target))
            if answers.count == 1:
                _check_model(cfg, index, joint, answers.model_number, joint.servo.id, target)
                say(f"{joint.name}: its {joint.servo.model} already answers at ID {joint.servo.id}, {target} baud")
                steps.append(SetupStep(joint.name, joint.servo.id, target, None))
            else:
                pending.append((index, joint))
    done_ids = {step.id for step in steps}
    # A joint whose servo keeps the factory identity (ID 1 at 57600) goes last: once it is
    # set up, every new factory servo would collide with it.
    pending.sort(key=lambda item: (item[1].servo.id, target) == (FACTORY_ID, FACTORY_BAUD))
    for index, joint in pending:
        ask(f"connect the servo for {joint.name} ({joint.servo.model}) to the bus, with no other new servo "
            f"connected")
        servo_id, baud, number = _wait_for_new_servo(port, target, done_ids, wait_s, poll_s, joint.name)
        _check_model(cfg, index, joint, number, servo_id, baud)
        if servo_id != joint.servo.id:
            set_id(port, servo_id, joint.servo.id, baud=baud)
        if baud != target:
            set_baud(port, joint.servo.id, target, baud=baud)
        change = Change(joint.servo.model, servo_id, baud, joint.servo.id, target)
        say(f"{joint.name}: ID {servo_id} at {baud} baud -> ID {joint.servo.id} at {target} baud, verified by ping")
        done_ids.add(joint.servo.id)
        steps.append(SetupStep(joint.name, joint.servo.id, target, change))
    return sorted(steps, key=lambda s: cfg.joint_names.index(s.joint))


def _wait_for_new_servo(port: str, target: int, done_ids: set[int], wait_s: float, poll_s: float,
                        joint: str) -> tuple[int, int, int]:
    """(id, baud, model number) of the one new servo, polling until ``wait_s`` has passed."""
    deadline = time.monotonic() + wait_s
    bauds = [FACTORY_BAUD] + ([target] if target != FACTORY_BAUD else [])
    while True:
        new = []
        for baud in bauds:
            with bus_at(port, baud) as bus:
                found, garbled = broadcast_ids(bus)
            if garbled:
                raise BackendError(
                    f"the answers at {baud} baud on {port} collide: more than one servo shares an ID (factory-new "
                    f"servos are all ID 1): connect only the servo for {joint}")
            new += [(i, baud, number) for i, (number, _) in found.items() if baud != target or i not in done_ids]
        if len(new) == 1:
            return new[0]
        if len(new) > 1:
            who = ", ".join(f"ID {i} at {b} baud" for i, b, _ in new)
            raise BackendError(f"more than one new servo answers on {port} ({who}): connect only the servo for "
                               f"{joint}, then run setup again")
        if time.monotonic() > deadline:
            raise BackendError(f"no new servo answered on {port} within {wait_s:.0f} s (looked at "
                               f"{', '.join(map(str, bauds))} baud for the servo of {joint}): check its cable and "
                               f"power; a servo set up elsewhere may need `quatgimbal servo list` and set-baud")
        time.sleep(poll_s)


def _check_model(cfg, index: int, joint, number: int, servo_id: int, baud: int) -> None:
    if model_name(number) != joint.servo.model:
        raise BackendError(
            f"the servo at ID {servo_id}, {baud} baud is an {model_name(number)}, but {cfg.path} "
            f"(joints[{index}].servo.model) expects an {joint.servo.model} for {joint.name}: connect the right "
            f"servo, or fix the config")
