"""Errors the store raises; the API turns each into a 4xx with its message."""


class StoreError(Exception):
    status = 400

    def __init__(self, message: str) -> None:
        super().__init__(message)
        self.message = message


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
