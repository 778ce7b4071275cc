"""The one error type the store layer raises for unusable stores."""

from __future__ import annotations


class StoreError(RuntimeError):
    """A store is missing, partial, corrupt or of an old schema version.

    The message names the path, what is wrong and what to run.
    """

    def __init__(self, path: object, problem: str, remedy: str) -> None:
        self.path = str(path)
        self.problem = problem
        self.remedy = remedy
        super().__init__(f"{problem}: {self.path}\n  remedy: {remedy}")


class LockLostError(StoreError):
    """This run's stage lock was taken over by another run (see `stores.locks.LeaseLock.assert_held`)."""
