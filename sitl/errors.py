"""Typed errors of the simulator; the CLI turns them into one-line messages."""


class SitlError(Exception):
    """Base class of simulator errors."""


class ConfigError(SitlError):
    """A world, airframe or CLI value is malformed; the message names file/key and expectation."""
