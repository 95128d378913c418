"""Errors the store raises; the API turns each into a 4xx with its message."""


class StoreError(Exception):
    status = 400

    def __init__(self, message: str, **extra: object) -> None:
        super().__init__(message)
        self.message = message
        self.extra = extra  # more fields for the error's JSON body


class NotFound(StoreError):
    status = 404


class Conflict(StoreError):
    """The request does not fit the participant's current step (or a duplicate)."""

    status = 409


class Invalid(StoreError):
    status = 422


class Closed(StoreError):
    status = 403


class Forbidden(StoreError):
    """Signed in, but this account's role does not allow it."""

    status = 403


class Unavailable(Closed):
    """The study takes no one now: ``reason`` is draft (not open yet), paused, closed or
    full; ``exit`` the study's "full" exit (code and/or redirect) where one applies."""

    def __init__(self, message: str, reason: str, exit: dict[str, object] | None) -> None:
        super().__init__(message, reason=reason, exit=exit)
        self.reason = reason
        self.exit = exit
