"""Decorators of RoboSeg's trees."""

from __future__ import annotations

import py_trees
from py_trees.common import Access, Status


class RetryUntilExhausted(py_trees.decorators.Retry):
    """``Retry`` that also gives up as soon as a blackboard flag says there is nothing left to try.

    The child is re-ticked after each failure, up to ``num_failures`` times (a hard bound); the flag (set, e.g., by
    the behaviour that hands out candidates) ends the retries early with the child's failure message.
    """

    def __init__(self, name: str, child: py_trees.behaviour.Behaviour, num_failures: int, exhausted_key: str):
        super().__init__(name=name, child=child, num_failures=num_failures)
        self.exhausted_key = exhausted_key
        self.bb = self.attach_blackboard_client(name=name)
        self.bb.register_key(key=exhausted_key, access=Access.READ)

    def update(self) -> Status:
        if self.decorated.status == Status.FAILURE and self.bb.exists(self.exhausted_key) \
                and self.bb.get(self.exhausted_key):
            self.failures += 1
            self.feedback_message = f"nothing left to try after {self.failures} attempt(s)"
            return Status.FAILURE
        return super().update()
